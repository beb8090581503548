"""The bench's nodes and models: own plans with big and directed turns, the autopilot's
command timeout and fall-backs, the radio's silences, wind, GPS errors."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace
from typing import Any

import pytest

from hil.bench import PointMassAdapter, apply_gps_noise, gps_error, make_plan
from hil.gps import GpsError
from hil.nodes import AutopilotNode, OwnPlan, PlanLeg, RadioLink
from hil.scenario import load_scenario
from hil.weather import WindField
from supervisor.geodesy import LocalFrame
from supervisor.io.manager import Received
from supervisor.model import AircraftLimits, LocalState

LAT, LON, ALT = 45.27, 27.96, 300.0


def _deg(plan: OwnPlan, t: float) -> float:
    return math.degrees(plan.targets(t)[0])


# -- own plans ----------------------------------------------------------------------------

def test_own_plan_turns_270_right_and_a_full_circle_left() -> None:
    w = math.radians(10.0)
    plan = OwnPlan([PlanLeg(0.0, 0.0, 0.0, 20.0),
                    PlanLeg(10.0, math.radians(270.0), 0.0, 20.0, turn_by=math.radians(270)),
                    PlanLeg(50.0, math.radians(270.0), 0.0, 20.0,
                            turn_by=math.radians(-360))], 0.0, turn_rate=w,
                   start_heading=0.0)
    assert _deg(plan, 15.0) == pytest.approx(50.0)  # right, not 90 left
    assert _deg(plan, 30.0) == pytest.approx(200.0)
    assert _deg(plan, 40.0) == pytest.approx(270.0)
    assert _deg(plan, 59.0) == pytest.approx(180.0)  # left, all the way round
    assert _deg(plan, 86.0) == pytest.approx(270.0)


def test_own_plan_turns_the_way_it_is_told() -> None:
    legs = [PlanLeg(0.0, math.radians(10), 0.0, 20.0),
            PlanLeg(1.0, math.radians(330), 0.0, 20.0, turn="right")]
    plan = OwnPlan(legs, 0.0, turn_rate=math.radians(10.0))
    assert _deg(plan, 2.0) == pytest.approx(20.0)  # the long way, as told
    assert _deg(plan, 33.0) == pytest.approx(330.0)


def test_own_plan_each_leg_turns_at_its_own_rate() -> None:
    plan = OwnPlan([PlanLeg(0.0, 0.0, 0.0, 20.0),
                    PlanLeg(10.0, math.radians(90), 0.0, 20.0, turn_rate=math.radians(2)),
                    PlanLeg(100.0, 0.0, 0.0, 25.0, turn_rate=math.radians(6))], 0.0)
    assert _deg(plan, 20.0) == pytest.approx(20.0)
    assert _deg(plan, 105.0) == pytest.approx(60.0)
    assert plan.targets(105.0)[2] == 25.0


def test_own_plan_altitude_legs_go_to_their_altitude() -> None:
    plan = OwnPlan([PlanLeg(0.0, 0.0, 1.0, 20.0), PlanLeg(10.0, 0.0, 0.0, 20.0, altitude=50.0),
                    PlanLeg(20.0, 0.0, -1.0, 20.0)], 300.0)
    assert plan.targets(5.0)[1] == pytest.approx(305.0)
    assert plan.targets(12.0)[1] == pytest.approx(350.0)
    assert plan.targets(25.0)[1] == pytest.approx(345.0)


def test_every_aircraft_carries_the_scenarios_plan_at_each_legs_rate() -> None:
    sc = load_scenario("v3").with_(legs=tuple(
        leg if i != 1 else type(leg)(135.0, 80.0, 0.0, 24.0)
        for i, leg in enumerate(load_scenario("v3").legs)))
    from hil.bench import build_formation, leg_turn_limits

    f = build_formation(sc)
    rates = leg_turn_limits(sc, f, AircraftLimits())
    assert rates[1] is not None and rates[0] is not None and rates[1] != rates[0]
    plan = make_plan(sc, f, AircraftLimits(), 300.0)
    assert plan.turn_rate_at(100.0) == pytest.approx(rates[1])


# -- the autopilot's command timeout ------------------------------------------------------

class FakeIO:
    """An IO manager that holds one SUP_Command the test sets."""

    def __init__(self) -> None:
        self.cmd: Received | None = None
        self.seq = 0

    def command(self, t: float, heading_deg: float, in_control: bool = True) -> None:
        self.seq += 1
        self.cmd = Received("SUP_Command", {
            "InControl": int(in_control), "TargetHeading": heading_deg, "HoldHeading": 1,
            "TargetAltitude": ALT, "HoldAltitude": 1, "TargetSpeed": 20.0, "HoldSpeed": 1},
            t, self.seq)

    def latest(self, name: str) -> Received | None:
        return self.cmd if name == "SUP_Command" else None


class FakeAircraft:
    """Records targets; its state is a fixed heading."""

    def __init__(self, heading: float = 0.0) -> None:
        self.targets: list[tuple[Any, Any, Any]] = []
        self.heading = heading

    def set_targets(self, h: float | None, a: float | None, v: float | None) -> None:
        self.targets.append((h, a, v))

    def state(self) -> Any:
        return SimpleNamespace(lat_deg=LAT, lon_deg=LON, alt_m=ALT, heading=self.heading,
                               course=self.heading)


def _plan_east(rate_deg: float | None = 3.0) -> OwnPlan:
    return OwnPlan([PlanLeg(0.0, math.radians(90.0), 0.0, 20.0)], ALT,
                   turn_rate=None if rate_deg is None else math.radians(rate_deg))


def _node(ac: Any, io: FakeIO, **kw: Any) -> AutopilotNode:
    return AutopilotNode(ac, io, gps_epoch_ms=0, lat0=LAT, **kw)  # type: ignore[arg-type]


def test_the_command_timeout_is_configurable() -> None:
    io, ac = FakeIO(), FakeAircraft()
    ap = _node(ac, io, plan=_plan_east(), command_timeout_s=3.0)
    io.command(0.0, 0.0)
    ap.apply_commands(0.0)
    ap.apply_commands(2.5)
    assert ap.in_control
    ap.apply_commands(3.1)
    assert not ap.in_control and ap.fallback == "own_plan"


def test_continue_holds_the_last_targets() -> None:
    io, ac = FakeIO(), FakeAircraft()
    ap = _node(ac, io, plan=_plan_east(), on_timeout="continue")
    io.command(0.0, 10.0)
    ap.apply_commands(0.0)
    n = len(ac.targets)
    for k in range(1, 50):
        ap.apply_commands(0.1 * k)
    assert not ap.in_control and len(ac.targets) == n  # nothing new after the timeout
    assert math.degrees(ac.targets[-1][0]) == pytest.approx(10.0)


def test_before_the_first_command_the_autopilot_flies_its_plan() -> None:
    io, ac = FakeIO(), FakeAircraft()
    ap = _node(ac, io, plan=_plan_east(None), on_timeout="continue")
    ap.apply_commands(0.0)
    assert math.degrees(ac.targets[-1][0]) == pytest.approx(90.0)


def test_own_plan_take_over_slews_from_the_current_heading() -> None:
    """The leader was steered north by its supervisor (e.g. avoiding a collision); its plan
    says east. Taking the plan back, its heading target turns at the plan's 3 deg/s from
    north, not straight to east."""
    io, ac = FakeIO(), FakeAircraft(heading=0.0)
    ap = _node(ac, io, plan=_plan_east(3.0), on_timeout="own_plan")
    for k in range(20):
        io.command(0.1 * k, 0.0)
        ap.apply_commands(0.1 * k)
    io.command(2.0, 0.0, in_control=False)  # the supervisor lets go at 2 s
    ap.apply_commands(2.0)
    assert math.degrees(ac.targets[-1][0]) == pytest.approx(0.0, abs=1e-9)
    ap.apply_commands(7.0)
    assert math.degrees(ac.targets[-1][0]) == pytest.approx(15.0)
    ap.apply_commands(40.0)
    assert math.degrees(ac.targets[-1][0]) == pytest.approx(90.0)


def test_loiter_circles_the_point_of_the_timeout_right_hand() -> None:
    frame = LocalFrame(LAT, LON, ALT)
    ac = PointMassAdapter(frame, LocalState(0.0, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0),
                          AircraftLimits())
    io = FakeIO()
    ap = _node(ac, io, plan=_plan_east(), on_timeout="loiter", loiter_radius_m=150.0)
    io.command(0.0, 0.0)
    ap.apply_commands(0.0)
    dists, bearings = [], []
    centre = None
    for k in range(1, 1500):
        ac.run_for(0.1)
        ap.apply_commands(0.1 * k)
        if centre is None and ap.fallback == "loiter":
            centre = (ac.pm.x, ac.pm.y)  # where it timed out
        if k > 900 and centre is not None:
            dx, dy = ac.pm.x - centre[0], ac.pm.y - centre[1]
            dists.append(math.hypot(dx, dy))
            bearings.append(math.atan2(dx, dy))
    assert ap.fallback == "loiter"
    assert all(140.0 < d < 160.0 for d in dists), (min(dists), max(dists))
    turned = sum(math.remainder(b - a, 2 * math.pi) for a, b in itertools.pairwise(bearings))
    assert turned > math.radians(180.0)  # clockwise about the point


def test_a_bad_on_timeout_is_refused() -> None:
    with pytest.raises(ValueError, match="on_timeout"):
        _node(FakeAircraft(), FakeIO(), on_timeout="land")


# -- radio, wind, GPS ---------------------------------------------------------------------

def test_radio_silence_is_an_interval_and_may_repeat() -> None:
    radio = RadioLink({}, latency_s=0.0, jitter_s=0.0, loss=0.0, range_m=1e4, seed=1)
    radio.silence(0, 10.0, 20.0)
    radio.silence(0, 30.0)
    assert not radio.is_silenced(0, 9.9) and radio.is_silenced(0, 10.0)
    assert not radio.is_silenced(0, 20.0) and radio.is_silenced(0, 1e6)
    assert not radio.is_silenced(1, 15.0)


def test_wind_changes_ramp_and_gusts_are_deterministic() -> None:
    sc = load_scenario("v3").with_(wind_ned=(0.0, 4.0, 0.0))
    from hil.scenario import WindChange

    w = WindField(sc.with_(wind_changes=(WindChange(100.0, 6.0, 0.0, 20.0),)))
    assert w.at(99.0) == pytest.approx((0.0, 4.0, 0.0))
    assert w.at(110.0) == pytest.approx((3.0, 2.0, 0.0))
    assert w.at(130.0) == pytest.approx((6.0, 0.0, 0.0))
    g = sc.with_(gust_speed=5.0, gust_period_s=4.0)
    a, b = WindField(g), WindField(g)
    assert a.gusts and a.gusts == b.gusts
    assert WindField(g.with_(seed=2)).gusts != a.gusts
    peak = max(math.hypot(n, e - 4.0) for n, e, _ in (a.at(0.1 * k) for k in range(2400)))
    assert 4.5 < peak <= 5.0 + 1e-9


def test_pointmass_drifts_with_the_wind() -> None:
    frame = LocalFrame(LAT, LON, ALT)
    ac = PointMassAdapter(frame, LocalState(0.0, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0),
                          AircraftLimits())
    ac.set_targets(0.0, ALT, 20.0)
    ac.set_wind(0.0, 5.0)
    ac.run_for(10.0)
    assert ac.pm.x == pytest.approx(50.0, abs=1.0) and ac.pm.y == pytest.approx(200.0, abs=2)


def test_gps_error_bias_walk_and_noise() -> None:
    bias = GpsError(bias_north=3.0, bias_east=-4.0, random_walk=0.0, noise=0.0, at_s=10.0,
                    until_s=20.0, seed=1)
    assert bias.offset(5.0) == (0.0, 0.0) and bias.offset(15.0) == (3.0, -4.0)
    assert bias.offset(20.0) == (0.0, 0.0)
    walk = GpsError(bias_north=0.0, bias_east=0.0, random_walk=1.0, noise=0.0, at_s=0.0,
                    until_s=math.inf, seed=1)
    ends = []
    for _ in range(200):
        w = GpsError(bias_north=0.0, bias_east=0.0, random_walk=1.0, noise=0.0, at_s=0.0,
                     until_s=math.inf, seed=len(ends))
        for k in range(101):
            n, _e = w.offset(k * 1.0)
        ends.append(n)
    spread = math.sqrt(sum(x * x for x in ends) / len(ends))
    assert 7.0 < spread < 13.0  # 1 m/sqrt(s) over 100 s: 10 m
    assert walk.offset(0.0) == (0.0, 0.0)


def test_gps_error_faults_reach_the_autopilots() -> None:
    from hil.scenario import Fault

    sc = load_scenario("v3").with_(faults=(
        Fault("gps_error", 5.0, 50.0, None, 0.0, bias_m=10.0),
        Fault("gps_error", 5.0, 50.0, 2, 0.0, bias_north_m=4.0)))
    aps = {i: SimpleNamespace(gps_errors=[], gps_noise_m=0.0) for i in (0, 1, 2)}
    apply_gps_noise(aps, sc, 0.0)  # type: ignore[arg-type]
    apply_gps_noise(aps, sc, 6.0)  # type: ignore[arg-type]  # installed once
    assert [len(a.gps_errors) for a in aps.values()] == [1, 1, 2]
    for i in (0, 1):
        n, e = aps[i].gps_errors[0].offset(10.0)
        assert math.hypot(n, e) == pytest.approx(10.0)
    assert aps[2].gps_errors[1].offset(10.0) == (4.0, 0.0)
    assert gps_error(sc, 0, 1).bias == gps_error(sc, 0, 1).bias  # from the seed
    assert gps_error(sc, 0, 1).bias != gps_error(sc, 0, 0).bias


def test_jsbsim_wind_can_change_in_flight() -> None:
    """A 5 m/s headwind set in flight: the airspeed jumps by it at once (the ground speed
    has inertia), and the next step writes nothing when the wind is unchanged."""
    from hil.fdm import JSBSimAircraft

    with JSBSimAircraft(lat_deg=LAT, lon_deg=LON, alt_m=ALT, heading_rad=0.0,
                        speed_mps=20.0) as ac:
        ac.run_for(1.0)
        before = ac.state()
        ac.set_wind(-5.0, 0.0, 0.0)
        ac.run_for(0.05)
        after = ac.state()
        assert after.airspeed - before.airspeed == pytest.approx(5.0, abs=0.5)
        assert after.ground_speed == pytest.approx(before.ground_speed, abs=0.5)
        written: list[str] = []
        real = ac.set_property

        def spy(name: str, value: float) -> None:
            written.append(name)
            real(name, value)

        ac.set_property = spy  # type: ignore[method-assign]
        ac.set_wind(-5.0, 0.0, 0.0)
        assert written == []


# -- faults on what the autopilot reports ----------------------------------------------------

def test_gps_noise_is_seeded_per_aircraft_from_the_scenario_seed() -> None:
    from hil.bench import make_autopilot

    sc = load_scenario("v3")

    def draws(scenario: Any, aircraft_id: int) -> list[float]:
        ap = make_autopilot(scenario, FakeAircraft(), FakeIO(), aircraft_id, None)  # type: ignore[arg-type]
        return [ap.rng.gauss(0.0, 1.0) for _ in range(3)]

    assert draws(sc, 1) != draws(sc, 2)  # every autopilot had Random(0): the same noise
    assert draws(sc, 1) == draws(sc, 1)  # deterministic
    assert draws(sc.with_(seed=sc.seed + 1), 1) != draws(sc, 1)  # the seed is not ignored


def test_gps_noise_ends_at_its_until_s() -> None:
    from hil.scenario import Fault

    sc = load_scenario("v3").with_(faults=(Fault("gps_noise", 5.0, 20.0, 1, 3.0),))
    aps = {i: SimpleNamespace(gps_errors=[], gps_noise_m=0.0) for i in (0, 1)}
    sigma = []
    for t in (4.0, 5.0, 19.9, 20.0, 30.0):
        apply_gps_noise(aps, sc, t)  # type: ignore[arg-type]
        sigma.append((aps[0].gps_noise_m, aps[1].gps_noise_m))
    assert sigma == [(0, 0), (0, 3.0), (0, 3.0), (0, 0), (0, 0)]


def test_battery_drain_and_gps_fix_loss_reach_the_autopilots() -> None:
    from hil.scenario import Fault

    sc = load_scenario("v3").with_(faults=(Fault("battery_drain", 10.0, 30.0, 1, 2.0),
                                           Fault("gps_fix_loss", 5.0, 8.0, None, 0.0)))
    aps = {i: SimpleNamespace(gps_errors=[], gps_noise_m=0.0) for i in (0, 1)}
    seen = []
    for t in (4.0, 6.0, 15.0, 60.0):
        apply_gps_noise(aps, sc, t)  # type: ignore[arg-type]
        seen.append([(a.gps_fix_lost, a.battery_drained) for a in aps.values()])
    assert seen == [[(False, 0.0), (False, 0.0)], [(True, 0.0), (True, 0.0)],
                    [(False, 0.0), (False, 10.0)], [(False, 0.0), (False, 40.0)]]


def test_the_radio_relays_one_encoding_of_a_broadcast_to_every_destination() -> None:
    """A broadcast's position and motion frames are encoded once and the same messages go
    on every other bus, with the bytes each destination's own encoder would give and each
    destination's transmit counter counting them."""
    from hil.benchbus import BenchBus
    from supervisor.io.bus import BusConfig
    from supervisor.io.contract import Contract
    from supervisor.io.manager import IOManager

    t = {"now": 0.0}
    nodes, taps, buses = {}, {}, []
    sender = None
    for i in (1, 2, 3):
        bus = BenchBus(f"radio-share-{i}")
        buses.append(bus)
        taps[i] = BenchBus(f"radio-share-{i}")
        nodes[i] = IOManager(Contract.load(), BusConfig("bench", f"radio-share-{i}"),
                             clock=lambda: t["now"], threaded=False, bus=bus)
        nodes[i].start()
    try:
        sender = IOManager(Contract.load(), BusConfig("bench", "radio-share-1"),
                           clock=lambda: t["now"], threaded=False, bus=taps[1])
        sender.start()
        position = {"Latitude": 45.27, "Longitude": 27.96}
        motion = {"Altitude": 300.0, "GroundSpeed": 20.0, "Course": 90.0,
                  "TimeOfValidity": 1200}
        assert sender.send("SUP_OwnPosition", position)
        assert sender.send("SUP_OwnMotion", motion)
        radio = RadioLink(nodes, latency_s=0.0, jitter_s=0.0, loss=0.0, range_m=1e4, seed=1)
        radio.step(0.0, {})
        got = {i: [taps[i].recv(0.0), taps[i].recv(0.0)] for i in (2, 3)}
        assert got[2][0] is got[3][0] and got[2][1] is got[3][1]
        reference = Contract.load()
        for msg, name, source in zip(got[2], ("RADIO_PeerPosition01", "RADIO_PeerMotion01"),
                                     ("SUP_OwnPosition", "SUP_OwnMotion"), strict=True):
            received = nodes[1].latest(source)
            assert received is not None
            assert (msg.arbitration_id, bytes(msg.data)) == reference.encode(
                name, dict(received.values))
        assert nodes[2].counters["tx_frames"] == nodes[3].counters["tx_frames"] == 2
    finally:
        for io in [*nodes.values(), *([sender] if sender is not None else [])]:
            io.shutdown()
        for bus in [*taps.values(), *buses]:
            bus.shutdown()
