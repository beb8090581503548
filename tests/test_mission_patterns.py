"""Mission patterns: survey lanes for a formation, expanding square, orbit, racetrack, and
``supervisor mission survey|square|orbit|racetrack`` (files written, errors, nothing written
on bad input)."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import pytest
from shapely import affinity
from shapely.geometry import Polygon

from supervisor.cli.main import main
from supervisor.errors import MissionError
from supervisor.formation.templates import make_formation
from supervisor.model import AircraftLimits
from supervisor.navigation.formation_pass import (
    formation_turn_radius,
    pattern_speed,
    slot_spacing_for,
    sweep_of,
)
from supervisor.navigation.mission import load_mission
from supervisor.navigation.patterns import expanding_square, orbit_radius, racetrack
from supervisor.navigation.sensor import camera, swath
from supervisor.navigation.survey import (
    formation_sweep,
    plan_survey,
    swath_strips,
    turnable,
)

LIMITS = AircraftLimits()
SPEED = pattern_speed(LIMITS)
SQUARE = Polygon([(0, 0), (1000, 0), (1000, 1000), (0, 1000)])
FOOTPRINT = 40.0
OVERLAP = 0.2


def v3_sweep(footprint: float = FOOTPRINT):
    f = make_formation("v", 3, slot_spacing_for(footprint, OVERLAP))
    return sweep_of(f, LIMITS, SPEED, footprint)


def covered(plan, area: Polygon) -> float:
    seen = swath_strips([[p.area_start, p.area_end] for p in plan.passes], plan.sweep.width)
    return seen.intersection(area).area / area.area


def leader_steps(plan) -> list[float]:
    """Lateral distance between consecutive passes' leader tracks."""
    out = []
    for a, b in itertools.pairwise(plan.passes):
        ax, ay = a.start
        bx, by = b.start
        ux, uy = a.end[0] - ax, a.end[1] - ay
        n = math.hypot(ux, uy)
        out.append(abs((bx - ax) * uy - (by - ay) * ux) / n)
    return out


def test_camera_footprint_is_the_pinhole_model() -> None:
    cam = camera(23.5, 15.6, 16.0)
    across, along = cam.footprint(120.0)
    assert across == pytest.approx(120.0 * 23.5 / 16.0)
    assert along == pytest.approx(120.0 * 15.6 / 16.0)
    assert swath(50.0).footprint(999.0) == (50.0, 50.0)
    with pytest.raises(MissionError, match="focal length"):
        camera(23.5, 15.6, 0.0)
    with pytest.raises(MissionError, match="height above ground"):
        cam.footprint(-5.0)


def test_v_of_three_covers_three_footprints_per_pass() -> None:
    sw = v3_sweep()
    assert sw.count == 3
    # slots one footprint less the overlap apart: the swath is 2 steps + one footprint
    assert sw.width == pytest.approx(2 * FOOTPRINT * (1 - OVERLAP) + FOOTPRINT)
    plan = plan_survey(SQUARE, sw, side_overlap=OVERLAP)
    # lane spacing: N footprints less the overlap, as a single aircraft's would be x N
    assert plan.lane_spacing == pytest.approx(3 * FOOTPRINT * (1 - OVERLAP))


def test_slots_wider_than_the_footprint_leave_a_gap() -> None:
    with pytest.raises(MissionError, match="never seen"):
        formation_sweep([-50.0, 50.0], 40.0, 200.0)


def test_square_field_is_covered_and_every_turn_is_flyable() -> None:
    sw = v3_sweep()
    plan = plan_survey(SQUARE, sw, side_overlap=OVERLAP)
    assert covered(plan, SQUARE) >= 0.999
    assert plan.skip > 1  # 96 m lanes, a 210 m turn radius: lanes are skipped
    steps = leader_steps(plan)
    assert min(steps) >= 2 * sw.turn_radius - 1e-6
    assert sorted(p.lane for p in plan.passes) == list(range(len(plan.passes)))


def test_single_aircraft_turns_on_adjacent_lanes_when_it_can() -> None:
    sw = sweep_of(None, LIMITS, SPEED, 200.0)
    plan = plan_survey(SQUARE, sw, side_overlap=OVERLAP)
    assert 2 * sw.turn_radius <= plan.lane_spacing
    assert all(abs(b.lane - a.lane) == 1 for a, b in itertools.pairwise(plan.passes))


def test_concave_area_is_split_into_cells_and_covered() -> None:
    # a U: lanes east-west (course 90) cross the notch, so the arms are separate cells
    u = Polygon([(0, 0), (1200, 0), (1200, 1000), (800, 1000), (800, 300), (400, 300),
                 (400, 1000), (0, 1000)])
    plan = plan_survey(u, sweep_of(None, LIMITS, SPEED, 60.0), side_overlap=OVERLAP,
                       angle_deg=90.0)
    assert plan.cells == 3
    assert all(turnable(a, b, 2 * plan.sweep.turn_radius)
               for a, b in itertools.pairwise(plan.passes))
    assert covered(plan, u) >= 0.995
    notch = Polygon([(420, 320), (780, 320), (780, 1000), (420, 1000)])
    for p in plan.passes:  # no pass is flown over the notch
        seg = Polygon([p.area_start, p.area_end, (p.area_end[0], p.area_end[1] + 0.1)])
        assert seg.intersection(notch).area == 0.0


def test_default_angle_gives_the_fewest_passes() -> None:
    strip = affinity.rotate(Polygon([(0, 0), (2000, 0), (2000, 250), (0, 250)]), -30.0,
                            origin=(0, 0))  # long side on course 120
    plan = plan_survey(strip, sweep_of(None, LIMITS, SPEED, 200.0), side_overlap=OVERLAP)
    assert plan.angle_deg % 180 == pytest.approx(120.0, abs=2.0)
    assert len(plan.passes) == 2


def test_bad_areas_and_lanes_are_errors() -> None:
    bowtie = Polygon([(0, 0), (1000, 1000), (1000, 0), (0, 1000)])
    with pytest.raises(MissionError, match="self-intersecting"):
        plan_survey(bowtie, v3_sweep())
    with pytest.raises(MissionError, match="empty"):
        plan_survey(Polygon(), v3_sweep())
    with pytest.raises(MissionError, match="larger than the area"):
        plan_survey(Polygon([(0, 0), (30, 0), (30, 30), (0, 30)]),
                    formation_sweep([], 40.0, 60.0))
    # an echelon turns far wider than its lanes: no skip order exists on a 1 km field
    ech = make_formation("echelon_right", 3, slot_spacing_for(FOOTPRINT, OVERLAP))
    with pytest.raises(MissionError, match="cannot turn"):
        plan_survey(SQUARE, sweep_of(ech, LIMITS, SPEED, FOOTPRINT), side_overlap=OVERLAP)


def test_expanding_square_first_leg_into_the_wind() -> None:
    pts = expanding_square((0.0, 0.0), 300.0, 6, 270.0, 100.0)  # wind from the west
    (x0, y0), (x1, y1) = pts[0], pts[1]
    assert x1 - x0 == pytest.approx(-300.0) and y1 == pytest.approx(y0)
    legs = [math.dist(a, b) for a, b in itertools.pairwise(pts)]
    assert legs == pytest.approx([300, 300, 600, 600, 900, 900])
    with pytest.raises(MissionError, match="needs between two turns"):
        expanding_square((0.0, 0.0), 150.0, 6, 0.0, 100.0)


def test_orbit_and_racetrack_respect_the_turn_radius() -> None:
    assert orbit_radius(None, 201.0) == 210.0
    with pytest.raises(MissionError, match="tighter"):
        orbit_radius(150.0, 200.0)
    pts = racetrack((0.0, 0.0), 0.0, 1000.0, 250.0, 200.0)
    ends = [(0.0, 500.0), (0.0, -500.0)]
    for x, y in pts:  # every point is on a straight or on a turn's circle
        on_straight = abs(abs(x) - 250.0) < 1e-6 and abs(y) <= 500.0 + 1e-6
        on_arc = any(abs(math.dist((x, y), c) - 250.0) < 1e-6 for c in ends)
        assert on_straight or on_arc
    with pytest.raises(MissionError, match="tighter"):
        racetrack((0.0, 0.0), 0.0, 1000.0, 100.0, 200.0)


def test_formation_turns_wider_than_one_aircraft() -> None:
    f = make_formation("v", 3, 50.0)
    assert formation_turn_radius(f, LIMITS, SPEED) > formation_turn_radius(None, LIMITS, SPEED)


# -- the CLI ----------------------------------------------------------------------------
FIELD = """name = "field"
ground_alt = 90.0
polygon = [[44.4300, 26.1000], [44.4300, 26.11255], [44.4390, 26.11255], [44.4390, 26.1000]]
[home]
lat = 44.4295
lon = 26.0995
alt = 90.0
"""


def run(tmp_path: Path, capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_cli_survey_writes_a_mission_and_plan_that_check_clean(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    area = tmp_path / "field.toml"
    area.write_text(FIELD)
    out, plan, png = tmp_path / "m.toml", tmp_path / "m.plan", tmp_path / "m.png"
    rc, text, _ = run(tmp_path, capsys, "mission", "survey", str(area), "--kind", "v",
                      "--swath", "40", "--alt", "190", "--out", str(out), "--plan", str(plan),
                      "--png", str(png))
    assert rc == 0, text
    assert "one aircraft" in text and "1/3 of it" in text
    m, q = load_mission(out), load_mission(plan)
    def flat(ms):
        return [v for w in ms.waypoints for v in (w.lat_deg, w.lon_deg, w.alt_m)]
    assert flat(m) == pytest.approx(flat(q))
    assert m.end == q.end == "return_home" and m.geofence is not None
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rc, text, _ = run(tmp_path, capsys, "mission", "check", str(out), str(plan))
    assert rc == 0, text
    rc, text, _ = run(tmp_path, capsys, "mission", "show", str(out), "--png",
                      str(tmp_path / "s.png"), "--area", str(area), "--swath", "104")
    assert rc == 0 and (tmp_path / "s.png").exists()


@pytest.mark.parametrize(("area_text", "args", "expect"), [
    (FIELD.replace("[44.4390, 26.11255], [44.4390, 26.1000]",
                   "[44.4390, 26.1000], [44.4390, 26.11255]"), (), "not simple"),
    (FIELD.replace("[[44.4300, 26.1000], [44.4300, 26.11255], [44.4390, 26.11255], "
                   "[44.4390, 26.1000]]", "[]"), (), "empty"),
    (FIELD, ("--swath", "3000"), "larger than the area"),
    (FIELD, ("--kind", "echelon_right"), "cannot turn"),
    (FIELD, ("--floor", "200", "--ceiling", "400"), "outside the fence"),
])
def test_cli_survey_bad_input_is_one_line_exit_2_nothing_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], area_text: str,
        args: tuple[str, ...], expect: str) -> None:
    area = tmp_path / "field.toml"
    area.write_text(area_text)
    out = tmp_path / "m.toml"
    argv = ["mission", "survey", str(area), "--alt", "190", "--out", str(out),
            "--plan", str(tmp_path / "m.plan")]
    if "--kind" not in args:
        argv += ["--kind", "v"]
    if "--swath" not in args:
        argv += ["--swath", "40"]
    rc, _, err = run(tmp_path, capsys, *argv, *args)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert expect in err and "field.toml" in err
    assert not out.exists() and not (tmp_path / "m.plan").exists()


def test_cli_square_orbit_racetrack(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                    ) -> None:
    common = ["--home", "44.4295,26.0995,90", "--centre", "44.44,26.11", "--alt", "190"]
    rc, _, err = run(tmp_path, capsys, "mission", "square", *common, "--swath", "200",
                        "--wind-from", "270", "--out", str(tmp_path / "sq.toml"))
    assert rc == 0, err
    sq = load_mission(tmp_path / "sq.toml")
    a, b = sq.local_points()[:2]
    assert math.degrees(math.atan2(b[0] - a[0], b[1] - a[1])) % 360 == pytest.approx(270.0)
    rc, _, err = run(tmp_path, capsys, "mission", "orbit", *common, "--kind", "v",
                     "--spacing", "40", "--out", str(tmp_path / "o.toml"))
    assert rc == 0, err
    o = load_mission(tmp_path / "o.toml")
    r = formation_turn_radius(make_formation("v", 3, 40.0), LIMITS, SPEED)
    assert o.end == "loiter" and o.loiter.radius_m >= r
    rc, _, err = run(tmp_path, capsys, "mission", "racetrack", *common, "--radius", "300",
                     "--out", str(tmp_path / "r.toml"), "--plan", str(tmp_path / "r.plan"))
    assert rc == 0, err
    assert load_mission(tmp_path / "r.toml").loop
    assert json.loads((tmp_path / "r.plan").read_text())["fileType"] == "Plan"
    rc, _, err = run(tmp_path, capsys, "mission", "orbit", *common, "--kind", "v",
                     "--spacing", "40", "--radius", "50", "--out", str(tmp_path / "x.toml"))
    assert rc == 2 and "tighter" in err and not (tmp_path / "x.toml").exists()


def _abreast5_sweep():
    f = make_formation("line_abreast", 5, slot_spacing_for(FOOTPRINT, OVERLAP,
                                                           "line_abreast"))
    return sweep_of(f, LIMITS, SPEED, FOOTPRINT)


def test_line_abreast_template_puts_the_leader_in_the_middle() -> None:
    f = make_formation("line_abreast", 5, 32.0)
    geo = {d.name: f.slot_geometry(d.name) for d in f.followers()}
    assert sorted(g.cross for g in geo.values()) == [-64.0, -32.0, 32.0, 64.0]
    assert all(g.along == 0.0 for g in geo.values())
    assert slot_spacing_for(40.0, 0.2, "line_abreast") == pytest.approx(32.0)
    sw = _abreast5_sweep()
    assert sw.width == pytest.approx(4 * 32.0 + 40.0) and sw.count == 5


def test_bulb_turns_fly_every_lane_where_skipping_cannot() -> None:
    sw = _abreast5_sweep()
    with pytest.raises(MissionError, match="--turns bulb"):
        plan_survey(SQUARE, sw, side_overlap=OVERLAP)  # 7 lanes, U-turns need 787 m
    plan = plan_survey(SQUARE, sw, side_overlap=OVERLAP, turns="bulb")
    assert plan.turns == "bulb" and covered(plan, SQUARE) >= 0.999
    assert all(abs(b.lane - a.lane) == 1 for a, b in itertools.pairwise(plan.passes))
    assert max(leader_steps(plan)) < 2 * sw.turn_radius  # every turn is a bulb
    # the route is smooth at the turn radius: every waypoint triple turns no tighter than
    # the radius (a chord's circumradius), and the turns reach beyond the pass ends only as
    # far as turn_extent says
    route = plan.route()
    r = sw.turn_radius
    for a, b, c in zip(route, route[1:], route[2:], strict=False):
        ab, bc, ca = math.dist(a, b), math.dist(b, c), math.dist(c, a)
        area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        if area2 > 1e-6 and min(ab, bc) > 1.0:
            assert ab * bc * ca / (2.0 * area2) >= 0.95 * r
    ends = max(abs(x - 500.0) for x, _ in route) - 500.0
    assert ends <= plan.turn_extent() - sw.outer + 1.0
    with pytest.raises(MissionError, match="turns"):
        plan_survey(SQUARE, sw, turns="loop")


def test_cli_survey_with_bulb_turns_writes_a_mission_that_checks(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    area = tmp_path / "field.toml"
    area.write_text(FIELD)
    out = tmp_path / "m.toml"
    rc, text, err = run(tmp_path, capsys, "mission", "survey", str(area), "--kind",
                        "line_abreast", "--count", "5", "--swath", "40", "--alt", "190",
                        "--turns", "bulb", "--out", str(out))
    assert rc == 0, err
    assert "bulb turns between close lanes" in text and "1/5 of it" in text
    assert "turns, transits and lead-ins" in text
    rc, text, _ = run(tmp_path, capsys, "mission", "check", str(out))
    assert rc == 0, text
