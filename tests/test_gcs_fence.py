"""Issue 12: the fence and rally mission protocols (MAV_MISSION_TYPE_FENCE, _RALLY), pure and
with a real pymavlink ground station on loopback UDP against the lock-step rig: downloads
give the mission's fence polygon and rally points (home without any); signed uploads that
check replace them, for the geofence check and a return home, and survive a restart; bad or
unsigned ones are refused with a MISSION_ACK error and a STATUSTEXT, the old ones kept.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import HOME, Rig, in_formation_flight
from test_gcs import Ground, statustexts
from test_gcs_mission import FENCED

from supervisor.formation.spec import FormationSpec
from supervisor.gcs import keys
from supervisor.gcs import mission_items as mi
from supervisor.gcs import route_store as rs
from supervisor.navigation.plan import Home, MissionFileError

LAT, LON, ALT = HOME
FENCE, RALLY = mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_RALLY
GLOBAL = mav.MAV_FRAME_GLOBAL_INT
REL = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def fence_item(seq: int, lat: float, lon: float, count: float, *,
               command: int = mi.FENCE_VERTEX) -> Any:
    return mav.MAVLink_mission_item_int_message(0, 0, seq, GLOBAL, command, 0, 1, count, 0, 0,
                                                0, round(lat * 1e7), round(lon * 1e7), 0.0,
                                                FENCE)


def square(d: float, lat: float = LAT, lon: float = LON) -> list[Any]:
    corners = [(lat - d, lon - d), (lat - d, lon + d), (lat + d, lon + d), (lat + d, lon - d)]
    return [fence_item(k, a, b, 4) for k, (a, b) in enumerate(corners)]


def rally_item(seq: int, lat: float, lon: float, alt: float, frame: int = REL) -> Any:
    return mav.MAVLink_mission_item_int_message(0, 0, seq, frame, mi.RALLY_POINT, 0, 1, 0, 0,
                                                0, 0, round(lat * 1e7), round(lon * 1e7), alt,
                                                RALLY)


def items(msgs: list[Any]) -> list[mi.Item]:
    return [mi.item_from_message(m) for m in msgs]


# ============================================================================ pure parts
def test_the_fence_and_rally_points_download_as_their_items() -> None:
    fence = mi.fence_items(FENCED)
    assert [(it.command, it.params[0], it.frame) for it in fence] == \
        [(5001, 4.0, mav.MAV_FRAME_GLOBAL)] * 4
    assert [(it.lat_deg, it.lon_deg) for it in fence] == list(FENCED.geofence.polygon)
    assert mi.fence_items(replace(FENCED, geofence=None)) == []
    (home,) = mi.rally_items(FENCED, FENCED.home)  # no rally points: home
    assert (home.command, home.frame, home.lat_deg, home.lon_deg, home.z) == (
        5100, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, LAT, LON, 0.0)
    rallied = replace(FENCED, rally_points=((LAT + 0.002, LON, ALT + 80.0),))
    assert [(it.frame, it.z) for it in mi.rally_items(rallied, FENCED.home)] == [
        (mav.MAV_FRAME_GLOBAL, ALT + 80.0)]
    # and they go back in as they came out
    assert mi.fence_from_items(fence, FENCED) == FENCED.geofence
    assert mi.rally_from_items(mi.rally_items(rallied, rallied.home), rallied,
                               rallied.home) == rallied.rally_points
    assert mi.rally_from_items([home], FENCED, FENCED.home) == ()
    # home as MISSION_ITEM_INT carries it (degE7): still "no rally points"
    odd = replace(FENCED, home=Home(44.430012345678, 26.100098765432, 90.0))
    (wire,) = mi.rally_items(odd, odd.home)
    sent = mi.item_from_message(mi.item_message(wire, 255, 190, mission_type=RALLY))
    assert sent.lat_deg != odd.home.lat_deg
    assert mi.rally_from_items([sent], odd, odd.home) == ()


def test_a_circle_fence_becomes_the_72_gon_of_a_plan_and_floor_and_ceiling_are_kept() -> None:
    floored = replace(FENCED, geofence=replace(FENCED.geofence, floor_m=320.0,
                                               ceiling_m=900.0))
    circle = mav.MAVLink_mission_item_int_message(0, 0, 0, GLOBAL, mi.FENCE_CIRCLE, 0, 1,
                                                  900.0, 0, 0, 0, round(LAT * 1e7),
                                                  round(LON * 1e7), 0.0, FENCE)
    spec = mi.fence_from_items(items([circle]), floored)
    assert len(spec.polygon) == 72 and (spec.floor_m, spec.ceiling_m) == (320.0, 900.0)


@pytest.mark.parametrize(("msgs", "why"), [
    ([fence_item(k, m.x / 1e7, m.y / 1e7, 2) for k, m in enumerate(square(0.01)[:2])],
     "needs at least 3 vertices"),
    ([fence_item(k, LAT + a, LON + b, 4) for k, (a, b) in
      enumerate([(-0.01, -0.01), (0.01, 0.01), (-0.01, 0.01), (0.01, -0.01)])],
     "self-intersecting"),
    (square(0.0005), r"the current route's waypoints\[0\] is outside the geofence polygon"),
    (square(0.004, LAT + 0.0045), "home is outside it"),
    ([*square(0.01)[:3], fence_item(3, LAT + 0.01, LON - 0.01, 5)], "is not the 4 vertices"),
    ([*square(0.01), fence_item(4, LAT, LON, 4, command=mi.FENCE_VERTEX_EXCLUSION)],
     "5002 not supported"),
    ([fence_item(0, LAT, LON, 0, command=mi.FENCE_RETURN)], "5000 not supported"),
    ([], "no fence items"),
    ([fence_item(0, LAT, LON, 1e9, command=mi.FENCE_CIRCLE)], "radius 1e\\+09 m is not in"),
    ([fence_item(0, LAT, LON, math.nan, command=mi.FENCE_CIRCLE)], "radius nan m"),
])
def test_a_bad_fence_is_refused_with_the_reason(msgs: list[Any], why: str) -> None:
    with pytest.raises(MissionFileError, match=why) as exc:
        mi.fence_from_items(items(msgs), FENCED)
    assert all(p.startswith("fence upload: ") for p in exc.value.problems)


@pytest.mark.parametrize(("msg", "why"), [
    (rally_item(0, LAT + 0.001, LON, 10.0), "below 30 m"),
    (rally_item(0, LAT + 0.05, LON, 100.0), "outside the geofence"),
    (rally_item(0, LAT + 0.001, LON, 20_000.0, GLOBAL), "out of range"),
    (fence_item(0, LAT, LON, 1), "not a rally point"),
])
def test_a_bad_rally_point_is_refused_with_the_reason(msg: Any, why: str) -> None:
    with pytest.raises(MissionFileError, match=why):
        mi.rally_from_items(items([msg]), FENCED, FENCED.home)


def test_a_ceiling_applies_to_rally_points() -> None:
    low = replace(FENCED, geofence=replace(FENCED.geofence, ceiling_m=ALT + 100.0))
    with pytest.raises(MissionFileError, match="above ceiling"):
        mi.rally_from_items(items([rally_item(0, LAT + 0.001, LON, 150.0)]), low, low.home)


# ================================================================ a real ground station
def typed_upload(g: Ground, target: int, msgs: list[Any], mtype: int, step: Any,
                 steps: int = 60) -> int:
    """Upload ``msgs`` as list ``mtype`` as QGroundControl does; the MISSION_ACK result."""
    g.drain()
    g.conn.mav.mission_count_send(target, 1, len(msgs), mtype)
    for _ in range(steps):
        step()
        for m in g.drain():
            if m.get_srcSystem() != target:
                continue
            if m.get_type() == "MISSION_REQUEST_INT" and m.mission_type == mtype:
                it = msgs[m.seq]
                it.target_system, it.target_component = target, 1
                g.conn.mav.send(it)
            elif m.get_type() == "MISSION_ACK":
                assert m.mission_type == mtype
                return int(m.type)
    raise AssertionError("no MISSION_ACK")


def typed_download(g: Ground, target: int, mtype: int, step: Any) -> list[Any]:
    g.drain()
    g.conn.mav.mission_request_list_send(target, 1, mtype)
    count, got = None, []
    for _ in range(40):
        step()
        for m in g.drain():
            if m.get_type() == "MISSION_COUNT" and m.mission_type == mtype:
                count = m.count
            elif m.get_type() == "MISSION_ITEM_INT" and m.seq == len(got):
                assert m.mission_type == mtype
                got.append(m)
            else:
                continue
            if count is not None and len(got) < count:
                g.conn.mav.mission_request_int_send(target, 1, len(got), mtype)
            elif count is not None:
                g.conn.mav.mission_ack_send(target, 1, mav.MAV_MISSION_ACCEPTED, mtype)
                return got
    raise AssertionError(f"download incomplete: {count}, {len(got)}")


def rig(v3: FormationSpec, port: int, key_file: Path, state: Path) -> Rig:
    return Rig(formation=v3, mission=FENCED, extra={
        "gcs": {"enabled": True, "url": f"udpout:127.0.0.1:{port}",
                "key_file": str(key_file)},
        "state": {"dir": str(state)}})


def test_fence_and_rally_round_trip_signed_only_checked_and_kept_across_a_restart(
        v3: FormationSpec, tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key = keys.generate(key_file)
    g, stranger = Ground(key), Ground(system=254)
    state = tmp_path / "state"
    state.mkdir()
    target = 2
    first = rig(v3, g.port, key_file, state)
    try:
        sup = first.sup
        assert sup is not None and sup.gcs is not None
        flight = in_formation_flight(first)
        flight.run(0.3)

        def step() -> None:
            flight.run(0.1)

        got = typed_download(g, target, FENCE, step)
        assert [(m.command, m.param1) for m in got] == [(5001, 4.0)] * 4
        assert [(m.x, m.y) for m in got] == [(round(a * 1e7), round(b * 1e7))
                                             for a, b in FENCED.geofence.polygon]
        (home,) = typed_download(g, target, RALLY, step)
        assert (home.command, home.x, home.y, home.z) == (
            5100, round(LAT * 1e7), round(LON * 1e7), 0.0)
        old_fence = sup.geofence
        assert old_fence is not None
        # more vertices than the check may take in one tick: NO_SPACE at the count
        assert typed_upload(g, target, [fence_item(0, LAT, LON, 101)] * 101, FENCE,
                            step) == mav.MAV_MISSION_NO_SPACE
        # unsigned: DENIED at once, counted
        (addr,) = g.conn.clients
        stranger.conn.port.sendto(stranger.conn.mav.mission_count_encode(
            target, 1, 4, FENCE).pack(stranger.conn.mav), addr)
        step()
        assert sup.gcs.counters["unsigned"] == 1
        # the route outside it: INVALID with the reason, the fence kept
        assert typed_upload(g, target, square(0.0005), FENCE, step) == mav.MAV_MISSION_INVALID
        assert sup.geofence is old_fence
        # a bigger one: accepted, the geofence check uses it from now on
        assert typed_upload(g, target, square(0.02), FENCE, step) == mav.MAV_MISSION_ACCEPTED
        assert sup.geofence is not old_fence and sup.geofence is not None
        far = sup.state.frame.to_enu(LAT + 0.015, LON, ALT)  # type: ignore[union-attr]
        assert sup.geofence.contains_xy(float(far[0]), float(far[1]))
        assert not old_fence.contains_xy(float(far[0]), float(far[1]))
        assert [m.x for m in typed_download(g, target, FENCE, step)] == [
            round((LAT - 0.02) * 1e7)] * 2 + [round((LAT + 0.02) * 1e7)] * 2
        # rally points: a bad one refused, then two accepted, relative altitudes made AMSL
        assert typed_upload(g, target, [rally_item(0, LAT + 0.001, LON, 5.0)], RALLY,
                            step) == mav.MAV_MISSION_INVALID
        assert sup.mission is not None and sup.mission.rally_points == ()
        rally = [rally_item(0, LAT + 0.002, LON, 80.0), rally_item(1, LAT, LON + 0.002, 90.0)]
        assert typed_upload(g, target, rally, RALLY, step) == mav.MAV_MISSION_ACCEPTED
        assert [round(p[2], 3) for p in sup.mission.rally_points] == [ALT + 80.0, ALT + 90.0]
        assert len(typed_download(g, target, RALLY, step)) == 2
        flight.run(0.3)
        g.drain()
        lines = statustexts(g.got)
        assert "new fence: 4 vertices" in lines and "new rally points: 2" in lines, lines
        assert any(t.startswith("fence refused: the current route's waypoints[0]")
                   for t in lines), lines
        assert any(t.startswith("rally points refused: item 0: altitude 5 m above home")
                   for t in lines), lines
        c = sup.gcs.missions.counters
        assert (c["fence_accepted"], c["rally_accepted"]) == (1, 1)
        fence, points = sup.mission.geofence, sup.mission.rally_points
    finally:
        first.close()
    second = rig(v3, g.port, key_file, state)  # a restart
    try:
        sup = second.sup
        assert sup is not None and sup.mission is not None
        assert sup.mission.geofence == fence
        assert sup.mission.rally_points == points
        assert sup.mission.waypoints == FENCED.waypoints  # the route is still the file's
        assert sup.counters["route_restored"] == 1
        kept = rs.decode((state / rs.FILE_NAME).read_text())
        assert kept.parts == {"fence", "rally"}
    finally:
        second.close()
        g.close()
        stranger.close()


def test_clearing_the_fence_is_refused_and_clearing_rally_points_goes_home(
        v3: FormationSpec, tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key = keys.generate(key_file)
    g = Ground(key)
    r = rig(v3, g.port, key_file, tmp_path)
    try:
        sup = r.sup
        assert sup is not None and sup.mission is not None
        flight = in_formation_flight(r)
        flight.run(0.3)

        def step() -> None:
            flight.run(0.1)

        assert typed_upload(g, 2, [rally_item(0, LAT + 0.002, LON, 80.0)], RALLY,
                            step) == mav.MAV_MISSION_ACCEPTED
        assert len(sup.mission.rally_points) == 1
        g.conn.mav.mission_clear_all_send(2, 1, FENCE)
        g.conn.mav.mission_clear_all_send(2, 1, RALLY)
        for _ in range(3):
            step()
        results = [(m.mission_type, m.type) for m in g.drain() if m.get_type() == "MISSION_ACK"]
        assert results == [(FENCE, mav.MAV_MISSION_DENIED), (RALLY, mav.MAV_MISSION_ACCEPTED)]
        assert sup.mission.geofence == FENCED.geofence and sup.mission.rally_points == ()
        # a count of 0 (QGroundControl's way to send no rally points) is a clear too
        assert typed_upload(g, 2, [], RALLY, step) == mav.MAV_MISSION_ACCEPTED
        assert typed_upload(g, 2, [], FENCE, step) == mav.MAV_MISSION_DENIED
        assert math.isfinite(sup.geofence.polygon[0][0])  # type: ignore[union-attr]
    finally:
        r.close()
        g.close()


@pytest.mark.parametrize(("alt", "fault"), [(ALT, False), (ALT + 310.0, True),
                                            (ALT - 60.0, True)])
def test_the_fence_floor_and_ceiling_are_altitudes_amsl_with_home_above_sea_level(
        v3: FormationSpec, alt: float, fault: bool) -> None:
    """Home at 300 m AMSL, floor 250 m, ceiling 600 m AMSL: at 300 m the aircraft is inside
    (the supervisor's states carry the altitude itself; the check once added home's altitude
    again and saw 600 m), at 610 m above the ceiling, at 240 m below the floor."""
    fenced = replace(FENCED, geofence=replace(FENCED.geofence, floor_m=250.0,
                                              ceiling_m=600.0))
    r = Rig(formation=v3, mission=fenced)
    try:
        flight = in_formation_flight(r)
        flight.own.alt = alt
        flight.run(0.5)
        assert r.sup is not None and r.sup.last is not None
        assert ("geofence" in r.sup.last.faults) is fault, r.sup.last.decision
    finally:
        r.close()
