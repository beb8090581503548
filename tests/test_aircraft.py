"""The bench's JSBSim aircraft (uav28) and its autopilot, through hil.fdm.JSBSimAircraft."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import jsbsim
import pytest

from hil.errors import PropertyError, SimulationError, SimulationInputError
from hil.fdm import AIRCRAFT_ROOT, AircraftTruth, JSBSimAircraft, check_properties
from supervisor import lifecycle
from supervisor.errors import SupervisorError
from supervisor.model import G, wrap_pi

LAT, LON, ALT = 47.0, 8.0, 300.0


@contextmanager
def flying(**kw: Any) -> Iterator[JSBSimAircraft]:
    """A uav28 in level flight (defaults: heading north, 20 m/s, 300 m AMSL)."""
    args: dict[str, Any] = {"lat_deg": LAT, "lon_deg": LON, "alt_m": ALT, "heading_rad": 0.0,
                            "speed_mps": 20.0}
    args.update(kw)
    with JSBSimAircraft(**args) as ac:
        yield ac


def fly(ac: JSBSimAircraft, seconds: float, step: float = 0.1) -> list[AircraftTruth]:
    """Fly ``seconds`` and return the state every ``step`` seconds."""
    out = []
    for _ in range(round(seconds / step)):
        ac.run_for(step)
        out.append(ac.state())
    return out


def hdg_err_deg(heading: float, target_deg: float) -> float:
    return abs(math.degrees(wrap_pi(heading - math.radians(target_deg))))


def test_model_loads_and_starts_at_the_initial_conditions() -> None:
    with flying(heading_rad=math.radians(135.0), speed_mps=22.0) as ac:
        s = ac.state()
        assert s.t == 0.0 and ac.time_s == 0.0
        assert s.lat_deg == pytest.approx(LAT, abs=1e-6)
        assert s.lon_deg == pytest.approx(LON, abs=1e-6)
        assert s.alt_m == pytest.approx(ALT, abs=0.1)
        assert s.airspeed == pytest.approx(22.0, abs=0.1)
        assert s.ground_speed == pytest.approx(22.0, abs=0.1)
        assert math.degrees(s.heading) == pytest.approx(135.0, abs=0.1)
        assert math.degrees(s.course) == pytest.approx(135.0, abs=0.1)
        assert abs(math.degrees(s.roll)) < 0.5
        assert 0.05 < s.throttle < 0.6  # motor running near cruise power
        assert 99.0 < s.battery_percent <= 100.0
        assert not s.stalled
        assert "uav28" in " ".join(lifecycle.open_resources())


def test_straight_cruise_holds_altitude_speed_and_heading() -> None:
    with flying() as ac:
        states = fly(ac, 60.0, 0.5)
    assert max(abs(s.alt_m - ALT) for s in states) < 3.0
    assert max(abs(s.airspeed - 20.0) for s in states) < 1.0
    assert max(hdg_err_deg(s.heading, 0.0) for s in states) < 2.0
    end = states[-1]
    # 60 s north at 20 m/s is about 1200 m = 0.0108 deg of latitude.
    assert end.lat_deg - LAT == pytest.approx(1200.0 / 111_200.0, rel=0.03)
    assert end.lon_deg == pytest.approx(LON, abs=1e-4)
    assert 0.1 < end.throttle < 0.5
    assert end.battery_percent < states[0].battery_percent  # the motor draws energy


@pytest.mark.parametrize(("target_deg", "sign"), [(90.0, 1.0), (270.0, -1.0)])
def test_90_degree_turn_respects_bank_limit_and_holds_altitude(target_deg: float,
                                                               sign: float) -> None:
    bank_limit = 35.0
    with flying(bank_limit_rad=math.radians(bank_limit)) as ac:
        ac.set_targets(math.radians(target_deg), None, None)
        states = fly(ac, 30.0, 0.1)
    # Turns the short way: right for 090, left for 270.
    assert sign * states[5].roll > math.radians(10.0)
    assert max(abs(math.degrees(s.roll)) for s in states) <= bank_limit + 3.0
    assert min(s.alt_m for s in states) > ALT - 10.0
    reached = next(s.t for s in states if hdg_err_deg(s.heading, target_deg) < 5.0)
    assert reached < 12.0  # ~19.7 deg/s at 35 deg bank and 20 m/s: 90 deg in about 7 s
    assert all(hdg_err_deg(s.heading, target_deg) < 2.0 for s in states if s.t > 15.0)
    # Turn rate at full bank is the coordinated-turn rate g tan(bank) / V.
    rates = [abs(wrap_pi(b.heading - a.heading)) / 0.1 for a, b in itertools.pairwise(states)]
    expected = G * math.tan(math.radians(bank_limit)) / 20.0
    assert max(rates) == pytest.approx(expected, rel=0.15)


def test_climb_ramp_at_3_fps_is_followed() -> None:
    rate = 3 * 0.3048  # 0.91 m/s
    with flying() as ac:
        errors, climb_rates = [], []
        while ac.time_s < 33.0 / rate + 15.0:
            target = ALT + min(30.0, rate * ac.time_s)
            ac.set_targets(None, target, None)
            ac.run_for(0.5)
            s = ac.state()
            errors.append(abs(s.alt_m - (ALT + min(30.0, rate * s.t))))
            if 10.0 < s.t < 30.0:
                climb_rates.append(s.vertical_speed)
        final = ac.state()
    assert max(errors) < 4.0
    assert min(climb_rates) == pytest.approx(rate, abs=0.15)
    assert max(climb_rates) == pytest.approx(rate, abs=0.15)
    assert final.alt_m == pytest.approx(ALT + 30.0, abs=1.0)
    assert final.airspeed == pytest.approx(20.0, abs=1.0)


def test_step_climb_is_limited_to_the_climb_rate() -> None:
    with flying(climb_limit_mps=3.0) as ac:
        ac.set_targets(None, ALT + 30.0, None)
        states = fly(ac, 30.0, 0.1)
    assert max(s.vertical_speed for s in states) < 3.4
    assert max(s.vertical_speed for s in states) > 2.7
    assert max(s.alt_m for s in states) < ALT + 31.0  # no overshoot beyond 1 m
    assert states[-1].alt_m == pytest.approx(ALT + 30.0, abs=0.5)
    assert min(s.airspeed for s in states) > 18.5


def test_speed_change_18_to_25() -> None:
    with flying(speed_mps=18.0) as ac:
        fly(ac, 5.0)
        assert ac.state().airspeed == pytest.approx(18.0, abs=0.3)
        ac.set_targets(None, None, 25.0)
        states = fly(ac, 30.0, 0.1)
    reached = next(s.t for s in states if s.airspeed > 24.0)
    assert reached < 15.0
    assert max(s.airspeed for s in states) < 26.5
    assert all(abs(s.airspeed - 25.0) < 1.0 for s in states if s.t > 20.0)
    assert max(abs(s.alt_m - ALT) for s in states) < 3.0


def test_stall_speed_is_near_12_mps() -> None:
    """Decelerate slowly at constant altitude until lift can no longer hold it."""
    with flying(speed_mps=16.0, speed_limits_mps=(5.0, 30.0)) as ac:
        assert not ac.state().stalled
        ac.set_targets(None, None, 6.0)  # below stall: the motor goes to idle
        stall = None
        for _ in range(400):
            ac.run_for(0.05)
            s = ac.state()
            if s.vertical_speed < -1.0:
                stall = s
                break
    assert stall is not None, "never stalled"
    assert 10.0 < stall.airspeed < 14.0
    assert stall.stalled


def test_speed_target_below_the_minimum_is_clamped() -> None:
    with flying() as ac:
        ac.set_targets(None, None, 5.0)
        states = fly(ac, 40.0, 0.5)
    assert min(s.airspeed for s in states) > 12.5
    assert states[-1].airspeed == pytest.approx(13.0, abs=0.5)
    assert not any(s.stalled for s in states)
    assert min(s.alt_m for s in states) > ALT - 3.0


def test_targets_persist_and_none_keeps_the_last() -> None:
    with flying() as ac:
        ac.set_targets(math.radians(45.0), 320.0, 22.0)
        ac.set_targets(None, 330.0, None)
        hdg, alt, spd = ac.targets()
        assert math.degrees(hdg) == pytest.approx(45.0)
        assert alt == pytest.approx(330.0)
        assert spd == pytest.approx(22.0)
        fly(ac, 40.0, 1.0)  # nobody sends anything: the autopilot holds its last targets
        s = ac.state()
    assert hdg_err_deg(s.heading, 45.0) < 2.0
    assert s.alt_m == pytest.approx(330.0, abs=2.0)
    assert s.airspeed == pytest.approx(22.0, abs=1.0)


def _scripted(ac: JSBSimAircraft) -> list[AircraftTruth]:
    ac.set_targets(math.radians(60.0), 310.0, 22.0)
    out = fly(ac, 10.0, 0.5)
    ac.set_targets(math.radians(300.0), 295.0, 18.0)
    return out + fly(ac, 10.0, 0.5)


def test_instances_are_independent_and_deterministic() -> None:
    with flying() as solo:
        reference = _scripted(solo)
    with flying() as a, flying() as b, flying(heading_rad=2.0, speed_mps=25.0) as other:
        a.set_targets(math.radians(60.0), 310.0, 22.0)
        b.set_targets(math.radians(60.0), 310.0, 22.0)
        other.set_targets(math.radians(200.0), 350.0, 28.0)
        sa: list[AircraftTruth] = []
        sb: list[AircraftTruth] = []
        for k in range(40):  # interleave the three, as the bench does
            if k == 20:
                a.set_targets(math.radians(300.0), 295.0, 18.0)
                b.set_targets(math.radians(300.0), 295.0, 18.0)
            for ac, log in ((a, sa), (b, sb), (other, None)):
                ac.run_for(0.5)
                if log is not None:
                    log.append(ac.state())
    assert sa == sb  # bit-identical
    assert sa == reference  # the third aircraft flying elsewhere changed nothing
    assert sa[-1].heading != pytest.approx(reference[0].heading)  # the script did something


def test_turbulence_is_seeded() -> None:
    def run(seed: int) -> list[AircraftTruth]:
        with flying(turbulence=3.0, seed=seed) as ac:
            return fly(ac, 20.0, 1.0)

    first, again, other = run(5), run(5), run(6)
    assert first == again
    assert first != other
    with flying() as calm:
        still = fly(calm, 20.0, 1.0)
    # Moderate turbulence moves the aircraft about; calm air hardly at all.
    spread = max(abs(math.degrees(s.roll)) for s in first)
    assert spread > 0.5
    assert spread > 3 * max(abs(math.degrees(s.roll)) for s in still)
    assert max(abs(s.alt_m - ALT) for s in first) < 10.0


def test_crosswind_gives_the_expected_crab_angle() -> None:
    wind_east = 5.0
    with flying(wind_ned_mps=(0.0, wind_east, 0.0)) as ac:
        s0 = ac.state()
        states = fly(ac, 30.0, 0.5)
    crab = math.degrees(math.atan2(wind_east, 20.0))  # 14.04 deg
    for s in (s0, *states[10:]):
        assert hdg_err_deg(s.heading, 0.0) < 2.0
        assert math.degrees(wrap_pi(s.course - s.heading)) == pytest.approx(crab, abs=0.5)
        assert s.ground_speed == pytest.approx(math.hypot(20.0, wind_east), abs=0.3)
        assert s.airspeed == pytest.approx(20.0, abs=0.5)
    assert s.lon_deg > LON  # drifted east


def test_misspelt_property_is_refused() -> None:
    with flying() as ac:
        with pytest.raises(PropertyError, match="ap/target-hedding-deg"):
            ac.set_property("ap/target-hedding-deg", 90.0)
        ac.set_property("ap/target-heading-deg", 90.0)  # the real one is fine
    jsbsim.FGJSBBase().debug_lvl = 0
    fdm = jsbsim.FGFDMExec(str(AIRCRAFT_ROOT))
    fdm.set_debug_level(0)
    fdm.set_aircraft_path(".")
    fdm.set_engine_path("engine")
    fdm.set_systems_path("systems")
    assert fdm.load_model("uav28")
    check_properties(fdm, ["ap/target-heading-deg", "fcs/throttle-cmd-norm"])
    with pytest.raises(PropertyError, match=r"ap/target-altitude-m\b.*ap/bank-limit-rad"):
        check_properties(fdm, ["ap/target-heading-deg", "ap/target-altitude-m",
                               "ap/bank-limit-rad"])
    assert issubclass(PropertyError, SupervisorError)
    assert issubclass(PropertyError, RuntimeError)


def test_missing_model_raises_a_clear_error(tmp_path: Any) -> None:
    with pytest.raises(SimulationError, match="could not load aircraft model 'nosuch'"):
        JSBSimAircraft(lat_deg=LAT, lon_deg=LON, alt_m=ALT, heading_rad=0.0, speed_mps=20.0,
                       model="nosuch")
    assert lifecycle.open_resources() == []


@pytest.mark.parametrize("kw", [{"heading_rad": math.nan}, {"speed_mps": 2.0},
                                {"dt": 0.0}, {"turbulence": 9.0}, {"lat_deg": 95.0},
                                {"wind_ned_mps": (0.0, math.inf, 0.0)}, {"seed": -1}])
def test_invalid_arguments_are_rejected(kw: dict[str, Any]) -> None:
    with pytest.raises(SimulationInputError):
        flying(**kw).__enter__()
    assert lifecycle.open_resources() == []


def test_bad_target_and_duration_rejected() -> None:
    with flying() as ac:
        with pytest.raises(ValueError, match="altitude_m"):
            ac.set_targets(None, math.nan, None)
        with pytest.raises(ValueError, match="seconds"):
            ac.run_for(-1.0)


def test_run_for_carries_the_sub_step_remainder() -> None:
    with flying(dt=0.01) as ac:
        for _ in range(10):
            ac.run_for(0.015)
        assert ac.time_s == pytest.approx(0.15, abs=1e-6)


def test_shutdown_is_idempotent_and_final() -> None:
    ac = JSBSimAircraft(lat_deg=LAT, lon_deg=LON, alt_m=ALT, heading_rad=0.0, speed_mps=20.0)
    assert lifecycle.open_resources()
    ac.shutdown()
    ac.shutdown()
    assert lifecycle.open_resources() == []
    with pytest.raises(SimulationError, match="shut down"):
        ac.run_for(1.0)
    with pytest.raises(SimulationError):
        ac.state()
