"""Issue 12: an uploaded route survives a restart (``supervisor/gcs/route_store.py``).

The store alone (atomic file, identity of the mission it replaced, checks again at start, a
corrupt or truncated file), then a real pymavlink ground station uploading to an in-process
supervisor that is shut down and started again on the same state directory.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import HOME, Rig, in_formation_flight
from test_gcs import Ground
from test_gcs_mission import FENCED, item, upload

from supervisor.formation.spec import FormationSpec
from supervisor.gcs import mission_items as mi
from supervisor.gcs import route_store as rs
from supervisor.navigation.plan import GeofenceSpec

LAT, LON, ALT = HOME
ROUTE = frozenset({"route"})


def uploaded() -> Any:
    """A route as an accepted upload makes it (over ``FENCED``)."""
    items = [mi.item_from_message(m) for m in (
        item(0, LAT + 0.003, LON, 100.0, p2=20.0),
        item(1, 0, 0, 0, command=178, frame=mav.MAV_FRAME_MISSION, p1=1, p2=18.0),
        item(2, LAT + 0.003, LON + 0.003, 120.0),
        item(3, 0, 0, 0, command=20, frame=mav.MAV_FRAME_MISSION))]
    return mi.route_from_items(items, FENCED, FENCED.home)


def small_fence() -> Any:
    """``FENCED`` with a fence too small for ``uploaded()`` (its waypoints outside)."""
    d = 0.002
    return replace(FENCED, geofence=GeofenceSpec(((LAT - d, LON - d), (LAT - d, LON + d),
                                                  (LAT + d, LON + d), (LAT + d, LON - d))))


# ====================================================================== the store alone
def test_a_saved_route_comes_back_the_same_and_the_file_is_replaced_atomically(
        tmp_path: Path) -> None:
    store = rs.RouteStore(tmp_path)
    ident = rs.mission_identity(FENCED)
    route = uploaded()
    assert store.save(route, ident, ROUTE) is None
    assert sorted(p.name for p in tmp_path.iterdir()) == [rs.FILE_NAME]  # no temp file left
    doc = json.loads((tmp_path / rs.FILE_NAME).read_text())
    assert doc["replaces"] == ident and doc["home"] == list(HOME)
    loaded = rs.RouteStore(tmp_path).load(FENCED, ident)
    assert loaded is not None and loaded[1] == ROUTE
    back = loaded[0]
    assert back.waypoints == route.waypoints and back.end == route.end == "return_home"
    assert back.geofence == FENCED.geofence and back.home == FENCED.home
    # a second upload replaces the first
    shorter = replace(route, waypoints=route.waypoints[:1], end="loiter")
    assert store.save(shorter, ident, ROUTE) is None
    again = store.load(FENCED, ident)
    assert again is not None and again[0].waypoints == route.waypoints[:1]
    assert store.counters["route_saved"] == 2 and store.counters["route_restored"] == 1


def test_the_identity_is_the_mission_files_hash(tmp_path: Path) -> None:
    f = tmp_path / "m.toml"
    f.write_text("a")
    a = rs.mission_identity(FENCED, f)
    f.write_text("b")
    assert a.startswith("sha256:") and a != rs.mission_identity(FENCED, f)
    assert rs.mission_identity(FENCED) == rs.mission_identity(replace(FENCED))
    assert rs.mission_identity(FENCED) != rs.mission_identity(small_fence())
    assert rs.mission_identity(None) == "none"


def one_error(caplog: pytest.LogCaptureFixture, path: Path) -> str:
    lines = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(lines) == 1, lines
    assert lines[0].startswith(str(path)) and "\n" not in lines[0]
    return lines[0]


@pytest.mark.parametrize(("mission", "same_identity", "why"), [
    ("small", True, "waypoints[0] is outside the geofence polygon"),
    ("fenced", False, "uploaded over another mission"),
])
def test_a_kept_route_that_no_longer_fits_its_mission_is_not_flown(
        tmp_path: Path, caplog: pytest.LogCaptureFixture, mission: str, same_identity: bool,
        why: str) -> None:
    store = rs.RouteStore(tmp_path)
    current = small_fence() if mission == "small" else FENCED
    ident = rs.mission_identity(current)
    assert store.save(uploaded(), ident if same_identity else "sha256:other", ROUTE) is None
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    assert store.load(current, ident) is None
    assert why in one_error(caplog, store.path)
    assert store.counters["route_restore_refused"] == 1


def test_a_kept_altitude_out_of_range_is_refused(tmp_path: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    store = rs.RouteStore(tmp_path)
    ident = rs.mission_identity(FENCED)
    store.save(uploaded(), ident, ROUTE)
    doc = json.loads(store.path.read_text())
    doc["route"][0][8] = 20_000.0  # z of the first waypoint
    store.path.write_text(json.dumps(doc))
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    assert store.load(FENCED, ident) is None
    assert "altitude 20000 m AMSL is out of range" in one_error(caplog, store.path)


@pytest.mark.parametrize("damage", [
    lambda text: text[: len(text) // 2],  # truncated: a write cut short
    lambda text: "",
    lambda text: "\x00\xff garbage",
    lambda text: json.dumps({"version": 1, "replaces": "x", "home": [1, 2, 3]}),
    lambda text: text.replace('"route": [', '"route": 5, "x": ['),
    lambda text: json.dumps({"version": 7}),
    lambda text: text.replace('"route": [[', '"route": [["three", '),
    lambda text: text.replace("[[", "[[1.5, ", 1),
    lambda text: json.dumps([1, 2, 3]),
    lambda text: text.replace('"home": [', '"home": ["north", '),
])
def test_a_corrupt_or_truncated_file_is_one_error_and_ignored(
        tmp_path: Path, caplog: pytest.LogCaptureFixture, damage: Any) -> None:
    store = rs.RouteStore(tmp_path)
    ident = rs.mission_identity(FENCED)
    store.save(uploaded(), ident, ROUTE)
    store.path.write_text(damage(store.path.read_text()))
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    assert store.load(FENCED, ident) is None
    assert "ignored, flying the mission file" in one_error(caplog, store.path)
    assert store.counters["route_file_corrupt"] == 1


def test_bytes_that_are_not_utf8_or_a_directory_in_its_place_are_ignored(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    store = rs.RouteStore(tmp_path)
    store.path.write_bytes(b"\xff\xfe\x00")
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    assert store.load(FENCED, "x") is None
    store.path.unlink()
    store.path.mkdir()
    assert store.load(FENCED, "x") is None
    assert store.counters["route_file_corrupt"] == 2
    # and saving over a directory is a counted error, not a crash
    assert store.save(uploaded(), "x", ROUTE) is not None
    assert store.counters["route_not_saved"] == 1


def test_no_file_is_no_route_and_no_error(tmp_path: Path,
                                          caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    assert rs.RouteStore(tmp_path).load(FENCED, "x") is None
    assert not caplog.records


# =========================================================== a supervisor restarted in flight
def rig(v3: FormationSpec, port: int, state: Path, mission: Any = FENCED) -> Rig:
    return Rig(formation=v3, mission=mission, extra={
        "gcs": {"enabled": True, "url": f"udpout:127.0.0.1:{port}"},
        "state": {"dir": str(state)}})


def test_a_supervisor_restarted_flies_the_route_uploaded_before(
        v3: FormationSpec, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Upload with pymavlink, stop the supervisor (a watchdog restart), start it again on
    the same state directory: it flies the uploaded route, not its mission's; started with a
    mission whose fence the route leaves, it flies the mission, with one error line."""
    g = Ground()
    route = [item(0, LAT + 0.003, LON, 100.0), item(1, LAT + 0.003, LON + 0.003, 120.0),
             item(2, LAT, LON + 0.003, 110.0)]
    first = rig(v3, g.port, tmp_path)
    try:
        assert first.sup is not None
        deployed = first.sup.config_id
        flight = in_formation_flight(first)
        flight.run(0.3)
        result, _ = upload(g, 2, route, lambda: flight.run(0.1))
        assert result == mav.MAV_MISSION_ACCEPTED
        uploaded_wps = first.sup.mission.waypoints  # type: ignore[union-attr]
        assert len(uploaded_wps) == 3
    finally:
        first.close()
    assert (tmp_path / rs.FILE_NAME).is_file()
    second = rig(v3, g.port, tmp_path)
    try:
        sup = second.sup
        assert sup is not None and sup.mission is not None
        assert sup.mission.waypoints == uploaded_wps
        assert sup.mission.geofence == FENCED.geofence
        assert sup.counters["route_restored"] == 1
        # its heartbeat still names the deployed mission: its followers fly the same file
        assert sup.config_id == deployed
        flight = in_formation_flight(second)
        flight.run(0.3)
        assert sup.route is not None and len(sup.route.mission.waypoints) == 3
    finally:
        second.close()
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    third = rig(v3, g.port, tmp_path, mission=small_fence())
    try:
        sup = third.sup
        assert sup is not None and sup.mission == small_fence()
        assert sup.counters["route_restore_refused"] == 1
        errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
        assert len(errors) == 1 and str(tmp_path / rs.FILE_NAME) in errors[0], errors
    finally:
        third.close()
        g.close()


def test_without_a_state_directory_the_upload_says_it_is_not_kept(
        v3: FormationSpec, tmp_path: Path) -> None:
    from test_gcs import make_rig, statustexts

    g = Ground()
    r = make_rig(v3, g.port, None)
    try:
        flight = in_formation_flight(r)
        flight.run(0.3)
        result, _ = upload(g, 2, [item(0, LAT + 0.003, LON, 100.0)], lambda: flight.run(0.1))
        assert result == mav.MAV_MISSION_ACCEPTED
        flight.run(0.3)
        g.drain()
        assert "new route: 1 waypoints (not kept across a restart: no state directory)" in \
            statustexts(g.got)
    finally:
        r.close()
        g.close()


def test_the_bench_keeps_an_upload_in_its_state_directory_for_the_next_run(
        tmp_path: Path) -> None:
    """``hil-bench fly --gcs URL --state-dir DIR``: a route uploaded to the bench's leader
    is flown by the leader of the next run on the same directory (a restart), and only by
    it."""
    from hil.bench import Bench
    from hil.scenario import load_scenario

    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=30.0)
    g = Ground()
    try:
        with Bench(sc, gcs=f"udpout:127.0.0.1:{g.port}", pace=False,
                   state_dir=tmp_path) as bench:
            k = 0
            samples: list[Any] = []

            def step() -> None:
                nonlocal k
                bench.step(k, samples)
                k += 1

            for _ in range(10):
                step()
            leader = bench.leader_id
            route = [item(0, sc.lat + 0.004, sc.lon + 0.004, 100.0),
                     item(1, sc.lat + 0.008, sc.lon + 0.002, 120.0)]
            assert upload(g, leader + 1, route, step)[0] == mav.MAV_MISSION_ACCEPTED
            flown = bench.supervisors[leader].mission
            assert flown is not None
        assert (tmp_path / f"aircraft{leader}" / rs.FILE_NAME).is_file()
        with Bench(sc, gcs=f"udpout:127.0.0.1:{g.port}", pace=False,
                   state_dir=tmp_path) as again:
            sup = again.supervisors[leader]
            assert sup.mission is not None and sup.mission.waypoints == flown.waypoints
            assert all(s.mission is None for i, s in again.supervisors.items() if i != leader)
    finally:
        g.close()
