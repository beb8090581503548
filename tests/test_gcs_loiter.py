"""Issue 12 item 5: the operator's "loiter here", from the ground link and from CAN.

MAV_CMD_NAV_LOITER_UNLIM (COMMAND_LONG and COMMAND_INT) and SET_MODE custom mode 103 from a
real pymavlink ground station on loopback UDP (as ``test_gcs.py``), and code 7 of
``GND_OperatorCommand`` on the virtual CAN bus, reach the same rules: the ACK, the
decision, the centre captured once (where the aircraft was, or a given centre inside the
geofence), resume back to formation; a centre that is not finite or outside the fence is
refused with the reason and counted.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import HOME, Flight, Rig, in_formation_flight
from test_gcs import AIRCRAFT, Ground, acks, statustexts

from supervisor.formation.spec import FormationSpec
from supervisor.gcs import keys
from supervisor.gcs.commands import (
    CMD_RESUME,
    MODE_LOITER,
    LoiterShape,
    map_loiter,
    map_loiter_message,
    map_mode,
)
from supervisor.geodesy import LocalFrame
from supervisor.model import Module
from supervisor.navigation.mission import parse_mission
from supervisor.navigation.plan import Mission

LOITER = mav.MAV_CMD_NAV_LOITER_UNLIM
SYSTEM = AIRCRAFT + 1
FRAME = LocalFrame(*HOME)
#: the fence: 2 km east-west by 3 km north-south round home
FENCE_EN = [(-1000.0, -1500.0), (1000.0, -1500.0), (1000.0, 1500.0), (-1000.0, 1500.0)]


def _latlon(east: float, north: float) -> tuple[float, float]:
    lat, lon, _ = FRAME.to_lla(east, north, 0.0)
    return float(lat), float(lon)


def fenced_mission() -> Mission:
    lat, lon = _latlon(0.0, 800.0)
    return parse_mission({
        "name": "fenced", "default_speed": 20.0,
        "home": {"lat": HOME[0], "lon": HOME[1], "alt": HOME[2]},
        "geofence": {"polygon": [list(_latlon(e, n)) for e, n in FENCE_EN]},
        "waypoints": [{"lat": lat, "lon": lon, "alt": 350.0}],
    }, "<fenced>")


# ================================================================ the pure mapping
@pytest.mark.parametrize(("lat", "lon", "center"), [
    (0.0, 0.0, None), (math.nan, math.nan, None), (0.0, math.nan, None),
    (45.001, 25.002, (45.001, 25.002)),
])
def test_loiter_unlim_here_or_a_given_centre(lat: float, lon: float,
                                             center: tuple[float, float] | None) -> None:
    m = map_loiter(lat, lon)
    assert (m.command, m.result, m.center) == ("loiter-here", mav.MAV_RESULT_ACCEPTED, center)


@pytest.mark.parametrize(("lat", "lon", "why"), [
    (math.inf, 25.0, "not finite"), (45.0, -math.inf, "not finite"),
    (45.0, 0.0, "both"), (math.nan, 25.0, "both"),
    (91.0, 25.0, "not a latitude"), (45.0, 181.0, "not a latitude"),
])
def test_a_bad_loiter_centre_is_denied_with_the_reason(lat: float, lon: float,
                                                       why: str) -> None:
    m = map_loiter(lat, lon)
    assert m.command is None and m.result == mav.MAV_RESULT_DENIED
    assert why in m.reason and m.reason.startswith("loiter:")


def test_set_mode_loiter_is_custom_mode_103() -> None:
    m = map_mode(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_LOITER)
    assert (MODE_LOITER, m.command, m.result) == (103, "loiter-here", mav.MAV_RESULT_ACCEPTED)


# ============================================================== a real ground station
@pytest.fixture
def ground() -> Iterator[Ground]:
    g = Ground()
    yield g
    g.close()


def make_rig(v3: FormationSpec, port: int, key_file: Path | None,
             mission: Mission | None = None) -> Rig:
    gcs: dict[str, Any] = {"enabled": True, "url": f"udpout:127.0.0.1:{port}",
                           "rates": {"global_position_int": 1}}
    if key_file is not None:
        gcs["key_file"] = str(key_file)
    return Rig(formation=v3, mission=mission, extra={"gcs": gcs})


def loiter_long(g: Ground, lat: float = math.nan, lon: float = math.nan) -> None:
    g.conn.mav.command_long_send(SYSTEM, 1, LOITER, 0, 0, 0, 0, 0, lat, lon, 0)


def until_decided(flight: Flight, action: str, seconds: float = 1.0) -> tuple[float, float]:
    """Step until the decision's action is ``action``; where this aircraft was on that
    tick (local east, north m), what it sent its autopilot telemetry from."""
    sup = flight.rig.sup
    assert sup is not None
    for _ in range(round(seconds / 0.1)):
        here = (flight.own.x, flight.own.y)
        flight.step()
        assert sup.last is not None
        if sup.last.decision.action == action:
            return here
    raise AssertionError(f"no {action!r} decision within {seconds} s: {sup.last}")


def test_loiter_unlim_is_accepted_loiters_where_it_was_and_resume_goes_back(
        v3: FormationSpec, tmp_path: Path) -> None:
    """Signed COMMAND_LONG, NaN centre: ACCEPTED, the rules' operator loiter, centred
    where the aircraft was when the rules took it, kept (not re-centred) until resume."""
    key_file = tmp_path / "fleet.key"
    g = Ground(keys.generate(key_file))
    rig = make_rig(v3, g.port, key_file)
    try:
        flight = in_formation_flight(rig)
        flight.run(1.0)
        sup = rig.sup
        assert sup is not None and sup.last is not None
        assert sup.last.module is Module.FORMATION
        g.drain()
        loiter_long(g)
        here = until_decided(flight, "loiter_here")
        d = sup.last.decision
        assert "operator: loiter here" in d.reason and "left its formation slot" in d.reason
        assert d.module is Module.NAVIGATION and d.rule == "operator-loiter"
        assert sup.last.command.in_control
        assert sup._op_loiter is not None
        seq, cx, cy, alt = sup._op_loiter
        assert math.hypot(cx - here[0], cy - here[1]) < 3.0  # predicted to the tick: ~1 m
        flight.run(3.0)  # flown on: still the same centre
        assert sup._op_loiter == (seq, cx, cy, alt)
        assert sup.last.decision.action == "loiter_here"
        got = g.drain()
        assert acks(got) == [(LOITER, mav.MAV_RESULT_ACCEPTED)]
        assert any("loiter here" in t for t in statustexts(got)), statustexts(got)
        g.command(SYSTEM, CMD_RESUME)
        until_decided(flight, "none")
        assert sup._op_loiter is None
        assert sup.last.module is Module.FORMATION
        assert acks(g.drain()) == [(CMD_RESUME, mav.MAV_RESULT_ACCEPTED)]
        assert sup.gcs is not None and sup.gcs.counters["loiter_refused"] == 0
    finally:
        rig.close()
        g.close()


def test_loiter_unlim_unsigned_is_refused_as_every_command(v3: FormationSpec,
                                                           tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    keys.generate(key_file)
    g = Ground()
    rig = make_rig(v3, g.port, key_file)
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        g.drain()
        loiter_long(g)
        flight.run(0.6)
        assert acks(g.drain()) == [(LOITER, mav.MAV_RESULT_DENIED)]
        assert rig.sup is not None and rig.sup.last is not None
        assert rig.sup.last.module is Module.FORMATION and rig.sup._op_loiter is None
        assert rig.sup.gcs is not None and rig.sup.gcs.counters["unsigned"] == 1
    finally:
        rig.close()
        g.close()


def test_a_centre_inside_the_fence_is_taken_from_command_int(v3: FormationSpec,
                                                             ground: Ground) -> None:
    rig = make_rig(v3, ground.port, None, fenced_mission())
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        lat, lon = _latlon(300.0, 600.0)
        ground.conn.mav.command_int_send(SYSTEM, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                         LOITER, 0, 0, 0, 0, 0, 0, round(lat * 1e7),
                                         round(lon * 1e7), 0)
        until_decided(flight, "loiter_here")
        sup = rig.sup
        assert sup is not None and sup._op_loiter is not None
        _, cx, cy, _ = sup._op_loiter
        assert math.hypot(cx - 300.0, cy - 600.0) < 0.1
        assert acks(ground.drain()) == [(LOITER, mav.MAV_RESULT_ACCEPTED)]
    finally:
        rig.close()


@pytest.mark.parametrize(("east", "north", "why"), [
    (5000.0, 0.0, "outside the geofence"),
    (950.0, 0.0, "less than the loiter radius"),  # 50 m inside: the circle is not
    (None, None, "not finite"),
])
def test_a_centre_outside_the_fence_or_not_finite_is_refused_and_counted(
        v3: FormationSpec, ground: Ground, east: float | None, north: float | None,
        why: str) -> None:
    rig = make_rig(v3, ground.port, None, fenced_mission())
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        lat, lon = (_latlon(east, north) if east is not None and north is not None
                    else (math.inf, math.inf))
        loiter_long(ground, lat, lon)
        flight.run(0.6)
        got = ground.drain()
        assert acks(got) == [(LOITER, mav.MAV_RESULT_DENIED)]
        texts = statustexts(got)
        assert any("refused" in t and why in t for t in texts), texts
        sup = rig.sup
        assert sup is not None and sup.gcs is not None and sup.last is not None
        assert sup.gcs.counters["loiter_refused"] == 1 and sup.gcs.counters["denied"] == 1
        assert sup.last.module is Module.FORMATION and sup._op_loiter is None
    finally:
        rig.close()


def test_without_a_fence_only_here_is_accepted(v3: FormationSpec, ground: Ground) -> None:
    rig = make_rig(v3, ground.port, None)
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        loiter_long(ground, *_latlon(100.0, 100.0))
        flight.run(0.6)
        got = ground.drain()
        assert acks(got) == [(LOITER, mav.MAV_RESULT_DENIED)]
        assert any("no geofence" in t for t in statustexts(got)), statustexts(got)
    finally:
        rig.close()


def test_set_mode_loiter_and_the_can_command_take_the_same_path(v3: FormationSpec,
                                                                ground: Ground) -> None:
    """SET_MODE 103 from the ground, then CAN code 7 (a new command: re-centred), then CAN
    RESUME: one operator-command path and one set of rules for both links."""
    rig = make_rig(v3, ground.port, None)
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        ground.conn.mav.set_mode_send(SYSTEM, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                      MODE_LOITER)
        until_decided(flight, "loiter_here")
        sup = rig.sup
        assert sup is not None and sup._op_loiter is not None
        first = sup._op_loiter
        flight.run(2.0)
        assert sup._op_loiter == first
        codes = {name: code for code, name in sup.codes.operator.items()}
        assert codes["loiter-here"] == 7
        # the ground link numbers its commands from 1 as the test's CAN radio does; both
        # share one seq space (one path), so the radio's next is made to differ
        rig._op_seq = 100
        rig.operator(codes["loiter-here"])
        flight.run(0.5)
        second = sup._op_loiter
        assert second is not None and second[0] != first[0]
        assert math.hypot(second[1] - first[1], second[2] - first[2]) > 30.0  # flown on
        assert sup.engine.faults.duplicate_commands >= 2  # the CAN repeats, taken once
        flight.run(2.0)
        assert sup._op_loiter == second
        rig.operator(codes["resume"])
        flight.run(0.5)
        assert sup._op_loiter is None and sup.last is not None
        assert sup.last.module is Module.FORMATION
    finally:
        rig.close()


# ================================================= radius, direction, altitude (param3, 7)
def test_param3_is_the_radius_negative_counter_clockwise_and_param7_the_altitude() -> None:
    m = map_loiter(math.nan, math.nan, -150.0, 80.0)
    assert (m.command, m.center, m.shape) == ("loiter-here", None,
                                              LoiterShape(150.0, -1, 80.0, True))
    assert map_loiter(0.0, 0.0, 0.0, 0.0).shape is None  # the defaults, as before
    assert map_loiter(0.0, 0.0, 200.0).shape == LoiterShape(200.0, 1, None, True)


@pytest.mark.parametrize(("radius", "altitude", "why"), [
    (math.inf, 0.0, "radius inf"), (-6000.0, 0.0, "up to 5000"),
    (100.0, math.inf, "altitude inf"), (100.0, -math.inf, "not finite"),
])
def test_a_bad_radius_or_altitude_is_denied(radius: float, altitude: float,
                                            why: str) -> None:
    m = map_loiter(math.nan, math.nan, radius, altitude)
    assert m.command is None and m.result == mav.MAV_RESULT_DENIED and why in m.reason


def test_command_int_altitude_is_in_its_frame() -> None:
    def cmd(frame: int, z: float) -> Any:
        return mav.MAVLink_command_int_message(SYSTEM, 1, frame, LOITER, 0, 0, 0, 0, -90.0,
                                               0, 0, 0, z)

    amsl = map_loiter_message("COMMAND_INT", cmd(mav.MAV_FRAME_GLOBAL_INT, 450.0))
    assert amsl.shape == LoiterShape(90.0, -1, 450.0, False)
    rel = map_loiter_message("COMMAND_INT", cmd(mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 50.0))
    assert rel.shape == LoiterShape(90.0, -1, 50.0, True)
    terrain = map_loiter_message("COMMAND_INT", cmd(mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 50))
    assert terrain.command is None and "AMSL" in terrain.reason


def floored_mission() -> Mission:
    m = fenced_mission()
    assert m.geofence is not None
    return replace(m, geofence=replace(m.geofence, floor_m=250.0, ceiling_m=600.0))


def loiter_shaped(g: Ground, radius: float, altitude: float = 0.0) -> None:
    g.conn.mav.command_long_send(SYSTEM, 1, LOITER, 0, 0, 0, radius, 0, math.nan, math.nan,
                                 altitude)


def test_a_loiter_here_with_radius_direction_and_altitude_is_flown_so(
        v3: FormationSpec, ground: Ground) -> None:
    """param3 -150 (counter-clockwise, 150 m), param7 80 m above home: the aircraft circles
    where it was, counter-clockwise, about 150 m out, commanded at home + 80 m."""
    rig = make_rig(v3, ground.port, None, floored_mission())
    try:
        flight = in_formation_flight(rig, follow_commands=True)
        flight.run(0.6)
        ground.drain()
        loiter_shaped(ground, -150.0, 80.0)
        until_decided(flight, "loiter_here")
        sup = rig.sup
        assert sup is not None and sup._op_loiter is not None
        assert acks(ground.drain()) == [(LOITER, mav.MAV_RESULT_ACCEPTED)]
        _, cx, cy, alt = sup._op_loiter
        assert alt == HOME[2] + 80.0 and sup._op_loiter_shape == (150.0, -1)
        angles: list[float] = []
        dists: list[float] = []
        for _ in range(600):  # 60 s: more than a lap at 20 m/s
            flight.step()
            assert sup.last is not None
            if sup.last.decision.action == "loiter_here":
                assert sup.last.command.altitude == pytest.approx(HOME[2] + 80.0)
            angles.append(math.atan2(flight.own.y - cy, flight.own.x - cx))
            dists.append(math.hypot(flight.own.x - cx, flight.own.y - cy))
        turned = sum(math.remainder(b - a, math.tau)
                     for a, b in itertools.pairwise(angles[200:]))
        assert turned > math.pi  # counter-clockwise: the angle from east grows
        assert 120.0 < sum(dists[300:]) / 300 < 180.0
    finally:
        rig.close()


def test_a_radius_tighter_than_the_airframe_flies_is_raised_and_said(
        v3: FormationSpec, ground: Ground) -> None:
    rig = make_rig(v3, ground.port, None, floored_mission())
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        loiter_shaped(ground, 10.0)
        until_decided(flight, "loiter_here")
        flight.run(0.3)
        got = ground.drain()
        sup = rig.sup
        assert sup is not None
        minimum, whose = sup._loiter_minimum()
        assert whose == "airframe's" and minimum > 10.0
        assert acks(got) == [(LOITER, mav.MAV_RESULT_ACCEPTED)]
        assert sup._op_loiter_shape == (minimum, 1)
        assert f"loiter: radius 10 m raised to {minimum:.0f} m, the airframe's minimum" in \
            statustexts(got), statustexts(got)
    finally:
        rig.close()


def test_a_formation_leader_may_not_loiter_tighter_than_its_followers_can_follow(
        v3: FormationSpec) -> None:
    rig = Rig(aircraft_id=0, formation=v3, mission=floored_mission(), extra={
        "gcs": {"enabled": True, "url": "udpout:127.0.0.1:9"}})
    try:
        sup = rig.sup
        assert sup is not None and sup.role == "leader" and sup._turn_limit is not None
        minimum, whose = sup._loiter_minimum()
        v = sup.config.limits.cruise_speed
        assert whose == "formation's" and minimum == pytest.approx(v / sup._turn_limit)
        plan = sup.loiter_plan(None, LoiterShape(50.0, -1, None))
        assert not isinstance(plan, str)
        assert plan.radius == pytest.approx(minimum) and plan.direction == -1
        assert "the formation's minimum" in plan.note
        wide = sup.loiter_plan(None, LoiterShape(minimum + 100.0, 1, None))
        assert not isinstance(wide, str) and wide.radius == minimum + 100.0 and not wide.note
    finally:
        rig.close()


@pytest.mark.parametrize(("radius", "altitude", "why"), [
    (0.0, -60.0, "240 m AMSL is below floor of the geofence (250 m)"),
    (0.0, 400.0, "700 m AMSL is above ceiling of the geofence (600 m)"),
    (2000.0, 0.0, "a 2000 m circle here leaves the geofence"),
])
def test_an_altitude_outside_the_floor_or_ceiling_or_a_circle_leaving_the_fence_is_denied(
        v3: FormationSpec, ground: Ground, radius: float, altitude: float, why: str) -> None:
    rig = make_rig(v3, ground.port, None, floored_mission())
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        loiter_shaped(ground, radius, altitude)
        flight.run(0.6)
        got = ground.drain()
        assert acks(got) == [(LOITER, mav.MAV_RESULT_DENIED)]
        assert any(t.startswith("refused: loiter: ") and why in t for t in statustexts(got)), \
            statustexts(got)
        sup = rig.sup
        assert sup is not None and sup.gcs is not None and sup._op_loiter is None
        assert sup.gcs.counters["loiter_refused"] == 1
    finally:
        rig.close()
