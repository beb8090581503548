"""Issue 12: the MAVLink mission protocol for the leader's route, with a real pymavlink ground
station on loopback UDP (as QGroundControl speaks it: MISSION_COUNT, MISSION_REQUEST_INT,
MISSION_ITEM_INT, MISSION_ACK), against a short point-mass bench flight and the lock-step rig.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import HOME, in_formation_flight
from test_gcs import Ground, acks, make_rig, statustexts

from supervisor.formation.spec import FormationSpec
from supervisor.gcs import keys
from supervisor.gcs import mission_items as mi
from supervisor.gcs import mission_protocol as mp
from supervisor.navigation.plan import GeofenceSpec, Home, Mission, MissionFileError, Waypoint

Step = Callable[[], None]
REL = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def item(seq: int, lat: float, lon: float, alt: float, *, command: int = 16,
         frame: int = REL, p1: float = 0.0, p2: float = 0.0) -> Any:
    """A MISSION_ITEM_INT as a ground station builds it (target filled in when sent)."""
    return mav.MAVLink_mission_item_int_message(0, 0, seq, frame, command, 0, 1, p1, p2, 0.0,
                                                math.nan, round(lat * 1e7), round(lon * 1e7),
                                                alt, 0)


def upload(g: Ground, target: int, items: list[Any], step: Step, *,
           answer: int | None = None, steps: int = 60) -> tuple[int, list[int]]:
    """Upload ``items`` as QGroundControl does; the MISSION_ACK result and the sequence
    numbers asked for. ``answer``: answer only that many requests (a dropped link)."""
    g.drain()  # (and learn the aircraft's addresses: pymavlink's udpin sends to those)
    g.conn.mav.mission_count_send(target, 1, len(items), 0)
    asked: list[int] = []
    for _ in range(steps):
        step()
        for m in g.drain():
            if m.get_srcSystem() != target:
                continue
            if m.get_type() == "MISSION_REQUEST_INT":
                asked.append(m.seq)
                if answer is None or len(asked) <= answer:
                    it = items[m.seq]
                    it.target_system, it.target_component = target, 1
                    g.conn.mav.send(it)
            elif m.get_type() == "MISSION_ACK":
                return m.type, asked
    raise AssertionError(f"no MISSION_ACK after {steps} steps (asked for {asked})")


def download(g: Ground, target: int, step: Step, steps: int = 40) -> list[Any]:
    """Download the route: MISSION_REQUEST_LIST, then each MISSION_REQUEST_INT."""
    g.drain()
    g.conn.mav.mission_request_list_send(target, 1, 0)
    count: int | None = None
    got: list[Any] = []
    for _ in range(steps):
        step()
        for m in g.drain():
            if m.get_srcSystem() != target:
                continue
            if m.get_type() == "MISSION_COUNT":
                count = m.count
            elif m.get_type() == "MISSION_ITEM_INT" and m.seq == len(got):
                got.append(m)
            else:
                continue
            if count is not None and len(got) < count:
                g.conn.mav.mission_request_int_send(target, 1, len(got), 0)
            elif count is not None:
                g.conn.mav.mission_ack_send(target, 1, mav.MAV_MISSION_ACCEPTED, 0)
                return got
    raise AssertionError(f"download incomplete: count {count}, {len(got)} items")


def texts(g: Ground) -> list[str]:
    return statustexts(g.got)


# ======================================================================== pure conversion
FENCED = Mission(
    home=Home(*HOME), waypoints=(Waypoint(HOME[0] + 0.001, HOME[1], HOME[2] + 100.0),),
    geofence=GeofenceSpec(((HOME[0] - 0.01, HOME[1] - 0.01), (HOME[0] - 0.01, HOME[1] + 0.01),
                           (HOME[0] + 0.01, HOME[1] + 0.01), (HOME[0] + 0.01, HOME[1] - 0.01))),
    source="fenced.toml")


def as_items(*msgs: Any) -> list[mi.Item]:
    return [mi.item_from_message(m) for m in msgs]


def test_items_to_a_route_keep_home_and_fence_and_round_trip() -> None:
    lat, lon, alt = HOME
    items = as_items(item(0, lat + 0.002, lon, 120.0, p2=15.0),
                     item(1, 0, 0, 0, command=178, frame=mav.MAV_FRAME_MISSION, p1=1, p2=18.0),
                     item(2, lat + 0.002, lon + 0.002, 150.0),
                     item(3, 0, 0, 0, command=20, frame=mav.MAV_FRAME_MISSION))
    route = mi.route_from_items(items, FENCED, FENCED.home)
    assert route.geofence == FENCED.geofence and route.home == FENCED.home
    assert [(round(w.alt_m, 3), w.speed, w.acceptance_radius) for w in route.waypoints] == [
        (alt + 120.0, None, 15.0), (alt + 150.0, 18.0, None)]
    assert route.end == "return_home" and not route.loop
    # downloaded (AMSL) and uploaded again: the same route
    again = mi.route_from_items(mi.items_of(route), FENCED, FENCED.home)
    assert again.waypoints == route.waypoints and again.end == route.end
    assert mi.waypoint_seqs(mi.items_of(route)) == [0, 2]


@pytest.mark.parametrize(("msgs", "why"), [
    ([item(0, HOME[0] + 0.05, HOME[1], 100.0)], "outside the geofence"),
    ([item(0, HOME[0] + 0.001, HOME[1], 20_000.0)], "out of range"),
    ([item(0, HOME[0] + 0.001, HOME[1], 100.0), item(1, HOME[0] + 0.001, HOME[1], 100.0)],
     "same position"),
    ([item(0, HOME[0] + 0.001, HOME[1], 100.0, command=19)], "not supported"),
    ([item(0, HOME[0] + 0.001, HOME[1], 100.0, frame=mav.MAV_FRAME_GLOBAL_TERRAIN_ALT)],
     "frame"),
])
def test_a_route_is_checked_like_a_mission_file_and_the_fence(msgs: list[Any],
                                                              why: str) -> None:
    with pytest.raises(MissionFileError, match=why) as exc:
        mi.route_from_items(as_items(*msgs), FENCED, FENCED.home)
    assert all(p.startswith("MAVLink upload: ") for p in exc.value.problems)


@pytest.mark.parametrize(("msg", "result"), [
    (item(0, 95.0, 11.0, 100.0), mav.MAV_MISSION_INVALID_PARAM5_X),
    (item(0, 45.0, 200.0, 100.0), mav.MAV_MISSION_INVALID_PARAM6_Y),
    (item(0, 45.0, 11.0, math.nan), mav.MAV_MISSION_INVALID_PARAM7),
    (item(0, 45.0, 11.0, 100.0, frame=mav.MAV_FRAME_LOCAL_NED), mav.MAV_MISSION_UNSUPPORTED_FRAME),
])
def test_a_bad_item_is_named_as_it_arrives(msg: Any, result: int) -> None:
    problem = mi.item_problem(mi.item_from_message(msg))
    assert problem is not None and problem[0] == result


# ============================================================ against a short bench flight
@pytest.fixture
def ground() -> Iterator[Ground]:
    g = Ground()
    yield g
    g.close()


def test_route_upload_and_download_round_trip_and_a_bad_upload_keeps_the_route(
        ground: Ground) -> None:
    """QGroundControl's mission protocol against the bench's leader: upload, download the
    same, set the current waypoint; a bad upload (a latitude of 95 degrees, an altitude out
    of range, 10^4 items) is refused with a MISSION_ACK error and a STATUSTEXT, and the
    route flown stays."""
    from hil.bench import Bench
    from hil.scenario import load_scenario

    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=30.0)
    with Bench(sc, gcs=f"udpout:127.0.0.1:{ground.port}", pace=False) as bench:
        samples: list[Any] = []
        k = 0

        def step() -> None:
            nonlocal k
            bench.step(k, samples)
            k += 1

        for _ in range(10):
            step()
        leader = bench.leader_id
        target = leader + 1
        sup = bench.supervisors[leader]
        assert download(ground, target, step) == []  # the bench's leader has no route yet
        # home, as QGroundControl asks for it at connection
        ground.conn.mav.command_long_send(target, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                          mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
        for _ in range(2):
            step()
        (home,) = [m for m in ground.drain() if m.get_type() == "HOME_POSITION"
                   and m.get_srcSystem() == target]
        assert (home.latitude, home.longitude, home.altitude) == (
            round(sc.lat * 1e7), round(sc.lon * 1e7), round(sc.alt * 1000))
        lat, lon = sc.lat, sc.lon
        route = [item(0, lat + 0.004, lon + 0.004, 100.0, p2=25.0),
                 item(1, 0, 0, 0, command=178, frame=mav.MAV_FRAME_MISSION, p1=1, p2=19.0),
                 item(2, lat + 0.008, lon + 0.002, 120.0),
                 item(3, lat + 0.006, lon - 0.003, 110.0)]
        result, asked = upload(ground, target, route, step)
        assert result == mav.MAV_MISSION_ACCEPTED, texts(ground)
        assert asked == [0, 1, 2, 3]
        flown = sup.mission
        assert flown is not None and len(flown.waypoints) == 3
        assert [round(w.alt_m - sc.alt, 3) for w in flown.waypoints] == [100.0, 120.0, 110.0]
        for _ in range(12):  # MISSION_CURRENT goes with the 1 Hz heartbeat
            step()
        ground.drain()
        assert sup.route is not None and sup.route.active_index == 0
        assert any(m.get_type() == "MISSION_CURRENT" and m.seq == 0 for m in ground.got)
        # the download is the route: positions to 1e-7 degrees, altitudes AMSL, the speed
        got = download(ground, target, step)
        assert [(m.seq, m.command) for m in got] == [(0, 16), (1, 178), (2, 16), (3, 16)]
        for sent, back in zip((route[0], route[2], route[3]), (got[0], got[2], got[3]),
                              strict=True):
            assert (back.x, back.y, back.frame) == (sent.x, sent.y, mav.MAV_FRAME_GLOBAL)
            assert back.z == pytest.approx(sent.z + sc.alt, abs=1e-3)
        assert got[0].param2 == 25.0 and got[1].param2 == 19.0
        # MISSION_SET_CURRENT to item 3 (the third waypoint), answered with MISSION_CURRENT
        ground.conn.mav.mission_set_current_send(target, 1, 3)
        for _ in range(3):
            step()
        assert sup.route.active_index == 2
        assert next(m.seq for m in ground.drain() if m.get_type() == "MISSION_CURRENT") == 3
        # the newer command form, and an item that is not there
        for seq, result, index in ((0, mav.MAV_RESULT_ACCEPTED, 0),
                                   (99, mav.MAV_RESULT_DENIED, 0),
                                   (3, mav.MAV_RESULT_ACCEPTED, 2)):
            ground.conn.mav.command_long_send(target, 1, mav.MAV_CMD_DO_SET_MISSION_CURRENT,
                                              0, seq, 0, 0, 0, 0, 0, 0)
            for _ in range(2):
                step()
            assert acks(ground.drain()) == [(mav.MAV_CMD_DO_SET_MISSION_CURRENT, result)]
            assert sup.route.active_index == index

        # bad uploads: refused, the route stays the same object
        bad_lat = [item(0, lat + 0.004, lon, 100.0), item(1, 95.0, lon, 100.0)]
        assert upload(ground, target, bad_lat, step)[0] == mav.MAV_MISSION_INVALID_PARAM5_X
        too_high = [item(0, lat + 0.004, lon, 100.0), item(1, lat, lon + 0.004, 20_000.0)]
        assert upload(ground, target, too_high, step)[0] == mav.MAV_MISSION_INVALID
        huge, asked = upload(ground, target, [item(0, lat, lon, 100.0)] * 10_000, step)
        assert (huge, asked) == (mav.MAV_MISSION_NO_SPACE, [])
        ground.conn.mav.mission_clear_all_send(target, 1, 0)
        for _ in range(3):
            step()
        ground.drain()
        assert sup.mission is flown and sup.route.active_index == 2
        lines = texts(ground)
        assert any(t.startswith("route refused: item 1: latitude 95") for t in lines), lines
        assert "route refused: waypoints[1]: altitude 20300 m AMSL is out of range " \
               "[-500, 12000]" in lines, lines  # in chunks, whole again
        assert any("10000 items refused" in t for t in lines), lines
        assert any("route clear refused" in t for t in lines), lines
        assert [m.seq for m in download(ground, target, step)] == [0, 1, 2, 3]
        c = bench.supervisors[leader].gcs.missions.counters  # type: ignore[union-attr]
        assert (c["mission_accepted"], c["mission_refused"]) == (1, 4)
        # the other aircraft were not touched
        assert all(s.mission is None for i, s in bench.supervisors.items() if i != leader)


# ===================================================== signing, timeouts, a second station
def test_only_signed_uploads_and_a_stalled_upload_is_asked_again_then_cancelled(
        v3: FormationSpec, tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key = keys.generate(key_file)
    g = Ground(key)
    stranger = Ground(system=254)  # no key
    rig = make_rig(v3, g.port, key_file)
    target = 2
    try:
        assert rig.sup is not None and rig.sup.gcs is not None
        flight = in_formation_flight(rig)
        flight.run(0.3)
        g.drain()

        def step() -> None:
            flight.run(0.1)

        lat, lon, _ = HOME
        route = [item(0, lat + 0.003, lon, 100.0), item(1, lat + 0.003, lon + 0.003, 100.0),
                 item(2, lat, lon + 0.003, 100.0)]
        # unsigned, from a station without the key: DENIED at once, counted
        (addr,) = g.conn.clients
        wire = stranger.conn.mav.mission_count_encode(target, 1, 3, 0).pack(stranger.conn.mav)
        stranger.conn.port.sendto(wire, addr)
        step()
        assert rig.sup.gcs.counters["unsigned"] == 1
        assert rig.sup.mission is None
        # the signed station's upload stalls after item 0: item 1 is asked for again every
        # second, and after 8 s without an item the upload is cancelled; no route
        result, asked = upload(g, target, route, step, answer=1, steps=120)
        assert result == mav.MAV_MISSION_OPERATION_CANCELLED
        assert asked[0] == 0 and set(asked[1:]) == {1} and 7 <= len(asked) - 1 <= 9, asked
        assert rig.sup.mission is None
        assert rig.sup.gcs.missions.counters["mission_timeouts"] == 1
        # then a whole signed upload is the route
        assert upload(g, target, route, step)[0] == mav.MAV_MISSION_ACCEPTED
        assert rig.sup.mission is not None and len(rig.sup.mission.waypoints) == 3
    finally:
        rig.close()
        g.close()
        stranger.close()


def test_a_second_station_cannot_cut_into_an_upload() -> None:
    """The protocol alone, time passed in: another station's MISSION_COUNT during an upload
    is DENIED and its items ignored; the first station's upload completes."""
    sent: list[Any] = []
    said: list[str] = []

    class Host:
        mission: Mission | None = None

        def route_mission(self) -> Mission | None:
            return self.mission

        def route_home(self) -> Home | None:
            return Home(*HOME)

        def upload_refused(self) -> str | None:
            return None

        def replace_route(self, mission: Mission) -> None:
            self.mission = mission

        def route_index(self) -> int | None:
            return 0 if self.mission else None

        def set_route_index(self, index: int) -> str | None:
            return None

    host = Host()
    p = mp.MissionProtocol(host, sent.append, lambda _sev, text: said.append(text))

    def msg(m: Any, src: int) -> Any:
        m.pack(mav.MAVLink(None, srcSystem=src, srcComponent=190))  # sets the header
        return m

    lat, lon, _ = HOME
    p.handle(msg(mav.MAVLink_mission_count_message(2, 1, 2, 0), 255), 0.0)
    p.handle(msg(mav.MAVLink_mission_count_message(2, 1, 1, 0), 254), 0.1)
    p.handle(msg(item(0, lat + 0.002, lon, 100.0), 254), 0.2)  # not its upload
    p.handle(msg(item(0, lat + 0.002, lon, 100.0), 255), 0.3)
    p.handle(msg(item(0, lat + 0.002, lon, 100.0), 255), 0.35)  # a duplicate: ignored
    p.handle(msg(item(1, lat + 0.002, lon + 0.002, 100.0), 255), 0.4)
    kinds = [(m.get_type(), getattr(m, "seq", getattr(m, "type", None)), m.target_system)
             for m in sent]
    assert kinds == [("MISSION_REQUEST_INT", 0, 255),
                     ("MISSION_ACK", mav.MAV_MISSION_DENIED, 254),
                     ("MISSION_REQUEST_INT", 1, 255),
                     ("MISSION_ACK", mav.MAV_MISSION_ACCEPTED, 255)]
    assert host.mission is not None and len(host.mission.waypoints) == 2
    assert p.counters["mission_item_unexpected"] == 1
    assert p.counters["mission_out_of_sequence"] == 1
    assert any("another under way" in t for t in said)


def test_a_flood_of_hostile_mission_messages_is_answered_or_counted_and_flies_on(
        v3: FormationSpec) -> None:
    """Requests out of range, items nobody asked for, counts of 65535, clears and request
    lists, 400 of them over 3 s: each answered or counted, the formation flown throughout,
    the ticks on time."""
    from supervisor.model import Module

    g = Ground()
    rig = make_rig(v3, g.port, None)
    target = 2
    try:
        sup = rig.sup
        assert sup is not None and sup.gcs is not None
        flight = in_formation_flight(rig)
        flight.run(0.6)
        g.drain()
        lat, lon, _ = HOME
        m = g.conn.mav
        t0 = time.perf_counter()
        for k in range(30):
            for _ in range(3):
                m.mission_request_int_send(target, 1, 60000, 0)
                m.send(item(7, lat, lon, 100.0))  # no upload under way
                m.mission_count_send(target, 1, 65535, 0)
                m.mission_request_list_send(target, 1, 255)  # a mission type nobody has
            m.mission_clear_all_send(target, 1, 0)
            flight.run(0.1)
            g.drain()  # (small datagrams fill a socket's buffer fast: read them as they come)
            assert sup.last is not None and sup.last.module is Module.FORMATION, k
        flight.run(0.5)
        elapsed = time.perf_counter() - t0
        c = sup.gcs.missions.counters
        assert c["mission_bad_request"] == 90 and c["mission_item_unexpected"] == 90
        assert c["mission_refused"] == 90 + 30  # the counts and the clears
        assert sup.mission is None and sup.gcs.link.counters["rx"] >= 390
        g.drain()
        results = [x.type for x in g.got if x.get_type() == "MISSION_ACK"]
        assert results.count(mav.MAV_MISSION_NO_SPACE) == 90
        assert results.count(mav.MAV_MISSION_INVALID_SEQUENCE) == 90
        assert elapsed < 10.0, elapsed  # 3.5 s of ticks, lock-step: about 1.5 s unloaded
    finally:
        rig.close()
        g.close()
