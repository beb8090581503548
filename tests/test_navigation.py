"""Navigation: mission files, QGC import, guidance closed-loop, geofence, virtual leader."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from supervisor.cli.main import main as cli_main
from supervisor.errors import MissionError
from supervisor.geodesy import LocalFrame
from supervisor.model import AircraftLimits, LocalState, Module, Proposal, wrap_pi
from supervisor.navigation import (
    Geofence,
    Home,
    Mission,
    MissionFileError,
    RouteFollower,
    VirtualLeader,
    Waypoint,
    load_mission,
    load_qgc_plan,
    loiter,
    loiter_radius,
    min_turn_radius,
    return_home,
)
from supervisor.navigation.checks import mission_problems

DATA = Path(__file__).parent / "data" / "missions"
LIMITS = AircraftLimits()
FRAME = LocalFrame(44.43, 26.10, 90.0)


# -- a tiny kinematic aircraft: proportional heading hold, bank-limited turn rate ------------
@dataclass
class Kinematic:
    x: float
    y: float
    alt: float
    course: float
    speed: float = 20.0
    k_psi: float = 0.5  # heading hold gain (1/s): time constant 2 s
    rate: float = 0.0
    vz: float = 0.0

    def step(self, prop: Proposal, dt: float, limits: AircraftLimits = LIMITS) -> None:
        assert prop.heading is not None and prop.speed is not None and prop.altitude is not None
        w_max = limits.max_turn_rate(self.speed)
        self.rate = max(-w_max, min(w_max, self.k_psi * wrap_pi(prop.heading - self.course)))
        self.course = (self.course + self.rate * dt) % (2 * math.pi)
        self.speed += max(-dt, min(dt, prop.speed - self.speed))
        self.vz = max(-limits.max_sink_rate, min(limits.max_climb_rate,
                                                 0.5 * (prop.altitude - self.alt)))
        self.alt += self.vz * dt
        self.x += self.speed * math.sin(self.course) * dt
        self.y += self.speed * math.cos(self.course) * dt

    def state(self, t: float, alt0: float = 90.0) -> LocalState:
        return LocalState(self.x, self.y, self.alt - alt0, self.speed, self.course, self.vz, t,
                          self.rate)


def write(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = """
[home]
lat = 44.43
lon = 26.10
alt = 90
[[waypoints]]
lat = 44.433
lon = 26.10
alt = 200
[[waypoints]]
lat = 44.433
lon = 26.11
alt = 200
"""


# -- mission files -----------------------------------------------------------------------
def test_load_example_toml_mission() -> None:
    m = load_mission(DATA / "square.toml")
    assert m.name == "field box" and m.loop and len(m.waypoints) == 4
    assert m.waypoints[1].speed == 24.0 and m.waypoints[2].acceptance_radius == 40.0
    assert m.acceptance_of(0) == 30.0 and m.acceptance_of(2) == 40.0
    assert m.speed_of(0, LIMITS) == 20.0 and m.speed_of(1, LIMITS) == 24.0
    assert m.loiter.radius_m == 100.0 and m.loiter.direction == 1
    assert m.geofence is not None and m.geofence.floor_m == 120.0
    pts = m.local_points()
    assert pts[0][0] == pytest.approx(0.0, abs=0.5) and pts[0][1] == pytest.approx(333, abs=2)
    assert pts[0][2] == pytest.approx(160.0, abs=0.1)  # 250 m AMSL, home at 90 m


def test_shipped_example_loads_and_checks_clean() -> None:
    m = load_mission(Path(__file__).parents[1] / "supervisor/data/missions/field_box.toml")
    assert mission_problems(m) == []


def test_bad_mission_collects_every_problem(tmp_path: Path) -> None:
    text = """
colour = "red"
[home]
lat = 44.43
lon = 26.10
alt = 90
[[waypoints]]
lat = 91.0
lon = 26.10
alt = 200
[[waypoints]]
lon = 26.10
alt = nan
[[waypoints]]
lat = 44.433
lon = 26.10
alt = 200
speed = -3
wind = 4
"""
    p = write(tmp_path, text)
    with pytest.raises(MissionFileError) as info:
        load_mission(p)
    probs = info.value.problems
    assert isinstance(info.value, MissionError) and isinstance(info.value, ValueError)
    assert all(line.startswith(f"{p}: ") for line in probs)
    joined = "\n".join(probs)
    assert "colour: unknown key" in joined
    assert "waypoints[0].lat: 91 is out of range" in joined
    assert "waypoints[1].lat: missing" in joined
    assert "waypoints[1].alt: must be finite" in joined
    assert "waypoints[2].speed: must be > 0" in joined
    assert "waypoints[2].wind: unknown key" in joined
    assert len(probs) == 6
    assert "\n" not in str(info.value)  # one line for the CLI


@pytest.mark.parametrize(("patch", "expect"), [
    ("waypoints = []\n[home]\nlat = 44.43\nlon = 26.10\nalt = 90\n", "waypoints: needs at least 1"),
    ("[home]\nlat = 44.43\nlon = 26.10\nalt = 90\n", "waypoints: missing"),
    (GOOD + "[[waypoints]]\nlat = 44.433\nlon = 26.11\nalt = 250\n",
     "waypoints[2]: same position as waypoints[1]"),
    (GOOD.replace("[home]\nlat = 44.43\nlon = 26.10\nalt = 90\n", ""), "home: missing"),
    ("loop = 1\n" + GOOD, "loop: must be true or false"),
    ('end = "crash"\n' + GOOD, "end: must be one of"),
    ('[loiter]\ndirection = "up"\n' + GOOD, "loiter.direction"),
    ("[geofence]\npolygon = [[44.42, 26.09], [44.44, 26.12], [44.42, 26.12], [44.44, 26.09]]\n"
     + GOOD, "geofence: polygon is self-intersecting"),
    ("[geofence]\npolygon = [[44.42, 26.09], [44.44, 26.12]]\n" + GOOD,
     "geofence: polygon needs at least 3 vertices"),
    ("[geofence]\nfloor = 300\nceiling = 200\npolygon = [[44.42, 26.09], [44.44, 26.09], "
     "[44.44, 26.12]]\n" + GOOD, "not below ceiling"),
])
def test_bad_mission_messages(tmp_path: Path, patch: str, expect: str) -> None:
    p = write(tmp_path, patch)
    with pytest.raises(MissionFileError) as info:
        load_mission(p)
    assert any(expect in line for line in info.value.problems), info.value.problems


def test_toml_syntax_error_names_line_and_column(tmp_path: Path) -> None:
    p = write(tmp_path, "[home]\nlat = 44.43\nlon = = 26\n")
    with pytest.raises(MissionFileError) as info:
        load_mission(p)
    assert str(info.value).startswith(f"{p}:3:7: ")


def test_missing_file_is_a_mission_error(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="cannot read"):
        load_mission(tmp_path / "nope.toml")


# -- QGroundControl import ----------------------------------------------------------------
def test_qgc_plan_import() -> None:
    m = load_qgc_plan(DATA / "survey.plan")
    assert m.home == Home(44.43, 26.10, 90.0)
    assert m.default_speed == 18.0 and m.end == "return_home"
    # takeoff: at home (lat/lon 0), 60 m relative -> 150 m AMSL
    assert (m.waypoints[0].lat_deg, m.waypoints[0].lon_deg, m.waypoints[0].alt_m) == (
        44.43, 26.10, 150.0)
    assert m.waypoints[1].alt_m == 190.0 and m.waypoints[1].acceptance_radius == 25.0
    assert m.waypoints[2].alt_m == 250.0  # relative 160 + 90
    assert m.waypoints[3].alt_m == 300.0  # frame 0: AMSL as is
    # DO_CHANGE_SPEED 23 m/s applies to the waypoints after it only
    assert [w.speed for w in m.waypoints] == [None, None, 23.0, 23.0]
    assert m.speed_of(1, LIMITS) == 18.0 and m.speed_of(3, LIMITS) == 23.0
    assert m.geofence is not None and len(m.geofence.polygon) == 4
    assert m.geofence.polygon[0] == (44.422, 26.095)
    assert m.rally_points == ((44.428, 26.101, 190.0),)
    assert any("command 206" in n and "skipped" in n for n in m.notes)
    assert mission_problems(m) == []


def _plan(items: list[dict[str, object]], fence: dict[str, object] | None = None) -> str:
    import json

    return json.dumps({
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "geoFence": fence or {"circles": [], "polygons": [], "version": 2},
        "mission": {"cruiseSpeed": 20, "plannedHomePosition": [44.43, 26.10, 90.0],
                    "items": items, "version": 2, "firmwareType": 12, "vehicleType": 1},
        "rallyPoints": {"points": [], "version": 2},
    }, indent=2)


def _wp(lat: float, lon: float, alt: float, frame: int = 3, cmd: int = 16) -> dict[str, object]:
    return {"type": "SimpleItem", "command": cmd, "frame": frame, "autoContinue": True,
            "params": [0, 0, 0, None, lat, lon, alt]}


def test_qgc_rejects_unsupported_items_naming_them(tmp_path: Path) -> None:
    items = [
        _wp(44.433, 26.10, 100),
        {"type": "ComplexItem", "complexItemType": "survey", "version": 5},
        _wp(44.434, 26.10, 100, cmd=19),  # NAV_LOITER_TIME
        _wp(44.435, 26.10, 100, frame=10),  # terrain frame
        {"type": "SimpleItem", "command": 177, "frame": 2, "params": [1, 2, 0, 0, 0, 0, 0]},
        _wp(44.436, 26.10, 100, cmd=20),
        _wp(44.437, 26.10, 100),
    ]
    p = write(tmp_path, _plan(items), "bad.plan")
    with pytest.raises(MissionFileError) as info:
        load_mission(p)
    probs = "\n".join(info.value.problems)
    assert "mission.items[1] (QGC item 2): complex item 'survey' is not supported" in probs
    assert "mission.items[2] (QGC item 3): command 19 (NAV_LOITER_TIME) is not supported" in probs
    assert "mission.items[3] (QGC item 4): altitude frame 10" in probs
    assert "mission.items[4] (QGC item 5): command 177 (DO_JUMP)" in probs
    assert "mission.items[6] (QGC item 7): follows RETURN_TO_LAUNCH" in probs


def test_qgc_relative_altitude_out_of_range(tmp_path: Path) -> None:
    p = write(tmp_path, _plan([_wp(44.433, 26.10, 12_000.0)]), "high.plan")
    with pytest.raises(MissionFileError, match=r"waypoints\[0\]: altitude 12090 m AMSL"):
        load_mission(p)


def test_qgc_circle_fence_and_land(tmp_path: Path) -> None:
    fence = {"version": 2, "polygons": [], "circles": [
        {"circle": {"center": [44.43, 26.10], "radius": 1000.0}, "inclusion": True,
         "version": 1}]}
    items = [_wp(44.433, 26.10, 100), _wp(44.431, 26.10, 0, cmd=21)]
    m = load_mission(write(tmp_path, _plan(items, fence), "c.plan"))
    assert m.end == "land" and m.waypoints[-1].alt_m == 90.0
    g = Geofence.from_mission(m)
    assert g is not None and len(g.polygon) == 72
    assert g.contains_xy(0.0, 990.0) and not g.contains_xy(0.0, 1001.0)


def test_qgc_json_syntax_error_and_wrong_file_type(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match=r"bad\.plan:3:1: "):
        load_mission(write(tmp_path, '{\n"fileType": "Plan",\n}', "bad.plan"))
    doc = _plan([_wp(44.433, 26.10, 100)]).replace('"Plan"', '"GeoFence"')
    with pytest.raises(MissionFileError, match='fileType: expected "Plan"'):
        load_mission(write(tmp_path, doc, "fence.plan"))


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-200, 200) | st.floats(allow_nan=True)
    | st.sampled_from(["Plan", "SimpleItem", "ComplexItem", "cw", "x"]),
    lambda kids: st.lists(kids, max_size=8) | st.dictionaries(
        st.sampled_from(["fileType", "version", "mission", "items", "plannedHomePosition",
                         "command", "frame", "params", "type", "geoFence", "polygons",
                         "circles", "polygon", "circle", "center", "radius", "inclusion",
                         "rallyPoints", "points", "cruiseSpeed", "home", "lat", "lon", "alt",
                         "waypoints", "geofence", "loiter", "direction", "floor", "ceiling",
                         "speed", "loop", "end"]), kids, max_size=8),
    max_leaves=40)


@settings(max_examples=300, deadline=None)
@given(_JSON)
def test_garbage_never_crashes_the_loaders(doc: object) -> None:
    from supervisor.navigation import parse_mission, parse_qgc_plan

    table = doc if isinstance(doc, dict) else {"waypoints": doc}
    for call in (lambda: parse_qgc_plan(doc), lambda: parse_mission(table)):
        try:
            call()
        except MissionFileError as exc:
            assert exc.problems and "\n" not in str(exc)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.floats(44.42, 44.44), st.floats(26.09, 26.11),
                          st.floats(-50, 300), st.sampled_from([0, 3, 10, 2])), max_size=6))
def test_random_plans_load_or_fail_cleanly(raw: list[tuple[int, float, float, float, int]]
                                          ) -> None:
    cmds = [16, 22, 21, 20, 178, 206]
    items = [{"type": "SimpleItem", "command": cmds[c], "frame": fr,
              "params": [0, 20, 0, None, lat, lon, alt]} for c, lat, lon, alt, fr in raw]
    import json

    from supervisor.navigation import parse_qgc_plan
    try:
        m = parse_qgc_plan(json.loads(_plan(items)), "p.plan")
    except MissionFileError as exc:
        assert all(line.startswith("p.plan: ") for line in exc.problems)
    else:
        assert m.waypoints and all(-500 <= w.alt_m <= 12_000 for w in m.waypoints)


# -- geofence ----------------------------------------------------------------------------
SQUARE = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0))
# L shape: full bottom strip y in [0, 50], left column x in [0, 50] up to y = 100.
ELL = ((0.0, 0.0), (100.0, 0.0), (100.0, 50.0), (50.0, 50.0), (50.0, 100.0), (0.0, 100.0))


def test_contains_boundary_and_concave() -> None:
    g = Geofence(SQUARE, floor_m=100.0, ceiling_m=300.0, alt0_m=90.0)
    assert g.contains(50, 50, 110)  # 200 m AMSL
    assert g.contains(0, 50, 110) and g.contains(100, 100, 110)  # edge, vertex
    assert not g.contains(100.001, 50, 110)
    assert g.violation(50, 50, 0) == "below floor"
    assert g.violation(50, 50, 250) == "above ceiling"
    assert g.violation(-1, 50, 110) == "outside polygon"
    ell = Geofence(ELL)
    assert ell.contains_xy(75, 25) and ell.contains_xy(25, 75)
    assert not ell.contains_xy(75, 75)  # the notch
    assert ell.contains_xy(50, 75) and ell.contains_xy(75, 50)  # notch edges


@settings(max_examples=300, deadline=None)
@given(st.floats(-20, 120), st.floats(-20, 120))
def test_concave_contains_matches_rectangles(x: float, y: float) -> None:
    fence = Geofence(ELL)
    assume(abs(fence.distance_to_boundary(x, y)) > 1e-5)  # boundary: inside by tolerance
    expect = (0 <= x <= 100 and 0 <= y <= 50) or (0 <= x <= 50 and 0 <= y <= 100)
    assert fence.contains_xy(x, y) == expect


@pytest.mark.parametrize("poly", [
    ((0, 0), (100, 100), (100, 0), (0, 100)),  # bowtie
    ((0, 0), (100, 0)),
    ((0, 0), (50, 0), (100, 0)),  # no area
    ((0, 0), (100, 0), (100, 100), (100, 100), (0, 100)),  # repeated vertex
])
def test_invalid_polygons_are_rejected(poly: tuple[tuple[float, float], ...]) -> None:
    with pytest.raises(MissionError, match="geofence polygon"):
        Geofence(poly)


def test_closed_ring_is_accepted() -> None:
    assert len(Geofence((*SQUARE, SQUARE[0])).polygon) == 4


def test_breach_lookahead() -> None:
    g = Geofence(SQUARE, floor_m=100.0, ceiling_m=300.0, alt0_m=90.0)
    east = LocalState(50, 50, 110, 10.0, math.pi / 2, 0.0, 0.0)
    assert g.breach(east, lookahead_s=3.0) is None
    assert g.breach(east, lookahead_s=10.0) == "will leave in 5.5 s (outside polygon)"
    sinking = replace(east, z=20.0, ground_speed=0.0, vertical_speed=-5.0)
    assert g.breach(sinking, lookahead_s=10.0) == "will leave in 2.5 s (below floor)"
    assert g.breach(replace(east, x=150.0)) == "outside polygon"
    assert g.breach(replace(east, z=0.0)) == "below floor"
    # turning inside: a tight circle never reaches the edge
    circling = replace(east, x=50.0, y=50.0, turn_rate=10.0 / 20.0)
    assert g.breach(circling, lookahead_s=60.0) is None


def test_altitude_corrects_for_earth_curvature() -> None:
    g = Geofence(((-1e4, -1e4), (1e4, -1e4), (1e4, 1e4), (-1e4, 1e4)), alt0_m=100.0)
    # 5 km out, local up 0 is ~1.96 m above the tangent plane's origin altitude
    assert g.altitude(5000.0, 0.0, 0.0) == pytest.approx(100.0 + 5000.0**2 / 2 / 6_371_000)


def test_route_crossing_the_geofence_is_reported_with_its_leg() -> None:
    m = load_mission(DATA / "crossing_fence.toml")
    g = Geofence.from_mission(m)
    assert g is not None
    probs = g.check_route(m)
    assert probs == ["leg waypoints[0] -> waypoints[1] crosses the geofence boundary"]
    assert m.waypoints and all(g.contains_xy(*p[:2]) for p in m.local_points())


def test_route_checks_outside_waypoint_altitude_loop_and_loiter() -> None:
    home = Home(44.43, 26.10, 90.0)
    fr = LocalFrame(home.lat_deg, home.lon_deg, home.alt_m)

    def ll(x: float, y: float) -> tuple[float, float]:
        lat, lon, _ = fr.to_lla(x, y, 0.0)
        return float(lat), float(lon)

    from supervisor.navigation.mission import GeofenceSpec

    fence = GeofenceSpec(tuple(ll(x, y) for x, y in ((-500, -500), (500, -500), (500, 500),
                                                     (-500, 500))), 100.0, 400.0)
    wps = (Waypoint(*ll(0, 400), 200.0), Waypoint(*ll(700, 400), 200.0),
           Waypoint(*ll(400, -400), 450.0), Waypoint(*ll(400, 400), 200.0))
    m = Mission(home, wps, geofence=fence, loop=True)
    g = Geofence.from_mission(m)
    assert g is not None
    probs = g.check_route(m)
    assert "waypoints[1] is outside the geofence polygon" in probs
    assert "waypoints[2] altitude 450.0 m is above ceiling" in probs
    assert "leg waypoints[0] -> waypoints[1] crosses the geofence boundary" in probs
    assert "leg waypoints[1] -> waypoints[2] crosses the geofence boundary" in probs
    assert not any("waypoints[2] -> waypoints[3]" in p for p in probs)
    assert not any("waypoints[3] -> waypoints[0]" in p for p in probs)
    # a route along the fence edge is inside; its end-of-route loiter circle is not
    edge = (Waypoint(*ll(-500, -500), 200.0), Waypoint(*ll(-500, 500), 200.0))
    probs = g.check_route(Mission(home, edge, geofence=fence))
    assert probs == ["loiter circle at waypoints[1] (radius 80 m) leaves the geofence"]


# -- guidance ------------------------------------------------------------------------------
def _fly(follower: RouteFollower, ac: Kinematic, seconds: float, dt: float = 0.1
         ) -> list[tuple[float, int, float, bool, float, float]]:
    log = []
    t = 0.0
    while t < seconds:
        out = follower.update(ac.state(t), t)
        log.append((t, out.active_index, out.cross_track_error, out.done, ac.x, ac.y))
        ac.step(out.proposal, dt)
        t += dt
    return log


def test_route_following_passes_every_waypoint_in_order() -> None:
    m = replace(load_mission(DATA / "square.toml"), loop=False)
    f = RouteFollower(m, FRAME, LIMITS)
    ac = Kinematic(0.0, 0.0, 250.0, math.radians(200.0))  # starts heading away
    log = _fly(f, ac, 240.0)
    assert [p.index for p in f.passed] == [0, 1, 2, 3]
    assert all(p.how == "acceptance radius" for p in f.passed)
    assert all(p.distance <= m.acceptance_of(p.index) for p in f.passed)
    assert f.done and log[-1][3]
    # bounded cross-track error: after the turn transient, the aircraft holds the leg
    pts = m.local_points(FRAME)
    for leg in (1, 2, 3):
        rows = [r for r in log if r[1] == leg and not r[3]]
        ax, ay, _ = pts[leg - 1]
        settled = [r for r in rows if math.hypot(r[4] - ax, r[5] - ay) > 400.0]
        assert max(abs(r[2]) for r in rows) < 60.0  # overshoot of a 90 deg turn
        assert settled and max(abs(r[2]) for r in settled) < 2.0
    # once done it loiters at the last waypoint
    lx, ly, _ = pts[3]
    r = loiter_radius(m.loiter.radius_m, 20.0, LIMITS)
    tail = [math.hypot(x - lx, y - ly) for (t, _, _, _, x, y) in log if t > 200.0]
    assert all(0.9 * r < d < 1.1 * r for d in tail)


def test_route_following_loops_and_commands_altitude_and_speed() -> None:
    m = load_mission(DATA / "square.toml")
    f = RouteFollower(m, FRAME, LIMITS)
    ac = Kinematic(0.0, 0.0, 250.0, 0.0)
    seen: dict[int, tuple[float | None, float | None]] = {}
    t = 0.0
    while t < 330.0:
        out = f.update(ac.state(t), t)
        seen.setdefault(out.active_index, (out.proposal.altitude, out.proposal.speed))
        assert out.proposal.source is Module.NAVIGATION and not out.done
        ac.step(out.proposal, 0.1)
        t += 0.1
    assert [p.index for p in f.passed][:6] == [0, 1, 2, 3, 0, 1]
    assert seen[1] == (250.0, 24.0) and seen[2] == (270.0, 20.0)


def test_speed_is_clamped_to_limits() -> None:
    wps = (Waypoint(44.433, 26.10, 200.0, speed=60.0), Waypoint(44.433, 26.11, 200.0, speed=5.0))
    m = Mission(Home(44.43, 26.10, 90.0), wps)
    f = RouteFollower(m, FRAME, LIMITS)
    assert f.update(LocalState(0, 0, 110, 20, 0, 0, 0), 0).proposal.speed == LIMITS.max_speed
    f.reset(1)
    assert f.update(LocalState(0, 0, 110, 20, 0, 0, 0), 0).proposal.speed == LIMITS.min_speed


def test_overshoot_switches_on_the_bisector_instead_of_circling_back() -> None:
    # waypoint 0 lies inside the aircraft's turn circle: it cannot be hit without a
    # circle back; with a 1 m acceptance radius it must switch by passing the perpendicular.
    fr = FRAME
    lat0, lon0, _ = fr.to_lla(30.0, 40.0, 160.0)
    lat1, lon1, _ = fr.to_lla(30.0, 1500.0, 160.0)
    wps = (Waypoint(float(lat0), float(lon0), 250.0, acceptance_radius=1.0),
           Waypoint(float(lat1), float(lon1), 250.0))
    m = Mission(Home(44.43, 26.10, 90.0), wps)
    f = RouteFollower(m, fr, LIMITS)
    ac = Kinematic(0.0, 0.0, 250.0, 0.0)
    turned = 0.0
    t = 0.0
    while not f.done and t < 200.0:
        c0 = ac.course
        ac.step(f.update(ac.state(t), t).proposal, 0.1)
        turned += abs(wrap_pi(ac.course - c0))
        t += 0.1
    assert f.passed[0].index == 0 and f.passed[0].how == "passed"
    assert f.passed[0].distance > 1.0
    assert f.done and turned < math.radians(200.0)  # no 360 deg circle back


def test_stale_own_state_is_dead_reckoned_to_now() -> None:
    m = Mission(Home(44.43, 26.10, 90.0), (Waypoint(44.433, 26.10, 200.0),))
    own = LocalState(0.0, 290.0, 110.0, 20.0, 0.0, 0.0, 0.0)
    f = RouteFollower(m, FRAME, LIMITS)
    assert not f.update(own, 0.0).done  # 43 m to go
    f2 = RouteFollower(m, FRAME, LIMITS)
    assert f2.update(own, 1.0).done  # 23 m to go at now = 1 s: inside the 30 m radius


def test_non_finite_own_state_gives_no_heading() -> None:
    m = load_mission(DATA / "square.toml")
    f = RouteFollower(m, FRAME, LIMITS)
    bad = LocalState(math.nan, 0.0, 110.0, 20.0, 0.0, 0.0, 0.0)
    out = f.update(bad, 0.0)
    assert out.proposal.heading is None and out.proposal.altitude == 250.0
    assert out.active_index == 0 and f.passed == []
    assert f.update(replace(bad, x=0.0), 0.1).proposal.heading is not None
    assert loiter(bad, (0.0, 0.0), 100.0, 1, 200.0, 20.0).heading is None


@pytest.mark.parametrize("direction", [1, -1, "ccw"])
@pytest.mark.parametrize("k_psi", [0.5, 1.0, 0.3])
def test_loiter_converges_to_the_circle(direction: int | str, k_psi: float) -> None:
    ac = Kinematic(600.0, -300.0, 200.0, 0.0, k_psi=k_psi)
    radius = 150.0
    dists, rates = [], []
    t = 0.0
    while t < 300.0:
        prop = loiter(ac.state(t), (0.0, 0.0), radius, direction, 200.0, 20.0, LIMITS)
        ac.step(prop, 0.1)
        if t > 150.0:
            dists.append(math.hypot(ac.x, ac.y))
            rates.append(ac.rate)
        t += 0.1
    assert 0.9 * radius < min(dists) and max(dists) < 1.1 * radius
    sign = 1 if direction == 1 else -1
    assert all(sign * r > 0 for r in rates)  # circling the asked way


def test_loiter_radius_is_at_least_the_minimum_turn_radius() -> None:
    rmin = min_turn_radius(25.0, LIMITS)
    assert rmin == pytest.approx(25.0**2 / (9.80665 * math.tan(LIMITS.max_bank)))
    assert loiter_radius(10.0, 25.0, LIMITS) == pytest.approx(1.25 * rmin)
    assert loiter_radius(500.0, 25.0, LIMITS) == 500.0
    prop = loiter(LocalState(0, 0, 0, 25, 0, 0, 0), (1000.0, 0.0), 10.0, 1, 150.0, 25.0)
    assert f"r={1.25 * rmin:.0f} m" in prop.reason
    with pytest.raises(ValueError, match="direction"):
        loiter(LocalState(0, 0, 0, 25, 0, 0, 0), (1000.0, 0.0), 100.0, 0, 150.0, 25.0)


def test_return_home_flies_home_then_loiters() -> None:
    ac = Kinematic(-2500.0, 1800.0, 200.0, math.radians(300.0))
    first = return_home(ac.state(0.0), (0.0, 0.0), 180.0, 22.0, 120.0)
    assert first.reason.startswith("return home") and first.altitude == 180.0
    t = 0.0
    last = first
    tail = []
    while t < 400.0:
        last = return_home(ac.state(t), (0.0, 0.0), 180.0, 22.0, 120.0)
        ac.step(last, 0.1)
        if t > 300.0:
            tail.append(math.hypot(ac.x, ac.y))
        t += 0.1
    assert last.reason.startswith("loiter at home")
    assert min(tail) > 0.9 * 120.0 and max(tail) < 1.1 * 120.0


def test_route_end_return_home() -> None:
    m = replace(load_mission(DATA / "crossing_fence.toml"), geofence=None)
    f = RouteFollower(m, FRAME, LIMITS)
    ac = Kinematic(0.0, 0.0, 200.0, 0.0)
    log = _fly(f, ac, 400.0)
    assert f.done and [p.index for p in f.passed] == [0, 1]
    hx, hy = m.home_xy(FRAME)
    assert math.hypot(log[-1][4] - hx, log[-1][5] - hy) < 1.1 * loiter_radius(80.0, 20.0, LIMITS)


# -- virtual leader ------------------------------------------------------------------------
T0 = 1_400_000_000.0  # a GPS time of week-seconds scale


def _check_continuous(vl: VirtualLeader, t_from: float, t_to: float, dt: float = 0.05) -> None:
    prev = vl.state_at(T0 + t_from)
    t = t_from + dt
    while t <= t_to:
        s = vl.state_at(T0 + t)
        step = math.hypot(s.x - prev.x, s.y - prev.y)
        assert step <= max(s.ground_speed, prev.ground_speed) * dt * 1.001 + 1e-6, t
        assert abs(wrap_pi(s.course - prev.course)) <= (
            LIMITS.max_turn_rate(s.ground_speed) / 1.4 * dt + 1e-9), t
        assert abs(s.z - prev.z) <= LIMITS.max_climb_rate * dt + 1e-6, t
        prev = s
        t += dt


def test_virtual_leader_is_continuous_and_flies_through_the_corners() -> None:
    m = replace(load_mission(DATA / "square.toml"), loop=False)
    vl = VirtualLeader(m, FRAME, T0)
    assert vl.tight_turns == [] and vl.period_s is None
    _check_continuous(vl, -30.0, vl.duration_s + 120.0)
    pts = m.local_points(FRAME)
    # passes close to every corner (fly-by arc: within R (sqrt 2 - 1) of a 90 deg corner)
    samples = [vl.state_at(T0 + k * 0.2) for k in range(int(vl.duration_s / 0.2) + 1)]
    for i, (px, py, _) in enumerate(pts):
        miss = min(math.hypot(s.x - px, s.y - py) for s in samples)
        bound = 2.5 if i in (0, len(pts) - 1) else vl.turn_radius * (math.sqrt(2) - 1) + 2.5
        assert miss <= bound, (i, miss)
    start = vl.state_at(T0)
    assert (start.x, start.y) == pytest.approx(pts[0][:2])
    assert start.z == pytest.approx(pts[0][2])
    # then it loiters at the end on a circle of the mission's loiter radius
    late = [vl.state_at(T0 + vl.duration_s + k) for k in range(100, 200, 7)]
    r = max(m.loiter.radius_m, vl.turn_radius)
    assert all(abs(s.turn_rate - s.ground_speed / r) < 1e-9 for s in late)


def test_virtual_leader_loop_is_periodic_and_continuous() -> None:
    m = load_mission(DATA / "square.toml")
    vl = VirtualLeader(m, FRAME, T0)
    assert vl.period_s is not None and vl.period_s > 100.0
    a, b = vl.state_at(T0 + 12.3), vl.state_at(T0 + 12.3 + 3 * vl.period_s)
    assert (a.x, a.y, a.z, a.course) == pytest.approx((b.x, b.y, b.z, b.course), abs=1e-4)
    _check_continuous(vl, -20.0, vl.period_s + 20.0)


def test_virtual_leader_speed_override_and_tight_turns() -> None:
    m = load_mission(DATA / "square.toml")
    vl = VirtualLeader(m, FRAME, T0, speed=22.0)
    assert {vl.state_at(T0 + k).ground_speed for k in range(0, 300, 11)} == {22.0}
    tight = VirtualLeader(m, FRAME, T0, turn_radius=2000.0)
    assert tight.tight_turns == [0, 1, 2, 3]
    with pytest.raises(ValueError):
        VirtualLeader(m, FRAME, T0, speed=-1.0)


@settings(max_examples=60, deadline=None)
@given(st.floats(-100.0, 2000.0, allow_nan=False))
def test_virtual_leader_is_deterministic_across_aircraft(dt: float) -> None:
    m = load_mission(DATA / "square.toml")
    a = VirtualLeader(m, FRAME, T0)
    b = VirtualLeader(load_mission(DATA / "square.toml"), LocalFrame(44.43, 26.10, 90.0), T0)
    assert a.state_at(T0 + dt) == b.state_at(T0 + dt)
    # an aircraft using another local frame agrees in geodetic terms
    other = LocalFrame(44.435, 26.105, 120.0)
    c = VirtualLeader(m, other, T0)
    ga, gc = FRAME.to_geo(a.state_at(T0 + dt)), other.to_geo(c.state_at(T0 + dt))
    e, n, u = FRAME.to_enu(gc.lat_deg, gc.lon_deg, gc.alt_m)
    sa = a.state_at(T0 + dt)
    assert math.hypot(float(e) - sa.x, float(n) - sa.y) < 0.05
    assert abs(float(u) - sa.z) < 0.05
    assert ga.ground_speed == gc.ground_speed


def test_follower_can_track_the_virtual_leader() -> None:
    """A follower steering at a point 60 m ahead on the leader keeps within a few metres."""
    m = load_mission(DATA / "square.toml")
    vl = VirtualLeader(m, FRAME, T0)
    s0 = vl.state_at(T0)
    ac = Kinematic(s0.x, s0.y, s0.z + 90.0, s0.course, speed=s0.ground_speed, k_psi=1.0)
    worst = 0.0
    for k in range(int(vl.period_s or 0) * 10):
        t = k * 0.1
        lead = vl.state_at(T0 + t + 3.0)
        bearing = math.atan2(lead.x - ac.x, lead.y - ac.y)
        now = vl.state_at(T0 + t)
        along = (ac.x - now.x) * math.sin(now.course) + (ac.y - now.y) * math.cos(now.course)
        ac.step(Proposal(Module.NAVIGATION, heading=bearing, altitude=now.z + 90.0,
                         speed=now.ground_speed - 0.2 * along), 0.1)
        if t > 20.0:
            worst = max(worst, math.hypot(ac.x - now.x, ac.y - now.y))
    assert worst < 25.0


# -- CLI -----------------------------------------------------------------------------------
def test_cli_check_reports_problems_one_per_line(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    bad = write(tmp_path, "[home]\nlat = 95\nlon = 26.1\nalt = 90\n")
    rc = cli_main(["mission", "check", str(DATA / "square.toml"),
                   str(DATA / "crossing_fence.toml"), str(bad)])
    out = capsys.readouterr().out.splitlines()
    assert rc == 2
    assert out[0].startswith(f"{DATA / 'square.toml'}: ok (4 waypoints")
    assert out[1] == (f"{DATA / 'crossing_fence.toml'}: leg waypoints[0] -> waypoints[1] "
                      "crosses the geofence boundary")
    assert f"{bad}: home.lat: 95 is out of range [-90, 90]" in out
    assert f"{bad}: waypoints: missing (at least one [[waypoints]] table)" in out


def test_cli_check_ok_and_show(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["mission", "check", str(DATA / "survey.plan")]) == 0
    capsys.readouterr()
    assert cli_main(["mission", "show", str(DATA / "square.toml")]) == 0
    out = capsys.readouterr().out
    assert "north-east" in out and "loop: back to waypoint 0, 778 m" in out
    assert "geofence: 4 vertices, floor 120 m, ceiling 400 m" in out and "checks: ok" in out
    rows = [ln for ln in out.splitlines() if ln.strip().startswith(("0 ", "1 ", "2 ", "3 "))]
    assert len(rows) == 4 and rows[-1].split()[-1] == "2704"


def test_cli_flyability_checks(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    text = GOOD.replace("alt = 200\n[[waypoints]]", "alt = 200\nspeed = 40\n[[waypoints]]", 1)
    text += "[[waypoints]]\nlat = 44.4331\nlon = 26.11\nalt = 400\n"
    rc = cli_main(["mission", "show", str(write(tmp_path, text))])
    out = capsys.readouterr().out
    assert rc == 2
    assert "waypoints[0].speed: 40 m/s is outside the airframe's 15..28 m/s" in out
    assert "waypoints[2]: only 11 m from waypoints[1], inside its acceptance radius" in out
    assert "leg waypoints[1] -> waypoints[2]: 200 m climb over 11 m" in out
