"""A formation leader flying a mission route: fly-by turns, and the turns it announces.

The leader's supervisor turns onto each leg at the formation's turn-rate limit, starting
where a fly-by turn at that rate rolls out on the next leg (``RouteFollower.switch_distance``)
and says so beforehand (``supervisor.navigation.route_intent``, sent as ``SUP_OwnIntent``),
as the bench's leader flying legs does (issue 15).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hil.bench import Bench
from hil.scenario import load_scenario
from supervisor.formation.intent import MAX_TURN_IN_S
from supervisor.model import AircraftLimits, LocalState
from supervisor.navigation import RouteFollower
from supervisor.navigation.plan import Home, Mission, Waypoint
from supervisor.navigation.route_intent import route_intent, turn_to
from supervisor.wind import Wind, air_targets

LIMITS = AircraftLimits()
EAST, NORTH = math.pi / 2, 0.0
RATE = math.radians(4.0)


def _mission(points: list[tuple[float, float]], loop: bool = False) -> Mission:
    """Waypoints given as (east, north) metres from home at 45.27 N 27.96 E."""
    lat0, lon0 = 45.27, 27.96
    m_per_deg_lon = 111_320.0 * math.cos(math.radians(lat0))
    wps = tuple(Waypoint(lat0 + n / 111_320.0, lon0 + e / m_per_deg_lon, 300.0)
                for e, n in points)
    return Mission(home=Home(lat0, lon0, 300.0), waypoints=wps, loop=loop, name="t")


def _at(x: float, y: float, course: float = EAST, t: float = 0.0) -> LocalState:
    return LocalState(x, y, 300.0, 20.0, course, 0.0, t)


def test_fly_by_switches_where_the_turn_rolls_out_on_the_next_leg() -> None:
    route = RouteFollower(_mission([(1000.0, 0.0), (1000.0, 1000.0), (0.0, 1000.0)]))
    own = _at(0.0, 0.0)
    route.update(own, 0.0)
    acc = route.mission.acceptance_of(0)
    assert route.switch_distance(own) == acc  # no turn rate: the acceptance radius
    radius = 20.0 / RATE
    # a 90 deg turn: R tan(45 deg) = R before the corner (capped at half of either leg)
    # (the legs' courses from geodesy: within a fraction of a degree of east and north)
    assert route.switch_distance(own, RATE) == pytest.approx(min(radius, 500.0), rel=0.01)
    assert route.switch_distance(own, math.radians(20.0)) == pytest.approx(
        max(acc, 20.0 / math.radians(20.0)), rel=0.01)
    # flown on, it switches there, not at the acceptance radius
    x = 0.0
    while not route.passed:
        x += 2.0
        route.update(_at(x, 0.0, t=x / 20.0), x / 20.0, turn_rate=RATE)
    assert route.passed[0].distance == pytest.approx(min(radius, 500.0), abs=2.5)


def test_a_sharp_turn_is_anticipated_no_more_than_max_flyby() -> None:
    route = RouteFollower(_mission([(2000.0, 0.0), (0.0, 10.0)]))  # nearly a U-turn
    own = _at(0.0, 0.0)
    route.update(own, 0.0)
    cap = route.params.max_flyby
    assert route.switch_distance(own, RATE) == pytest.approx(
        20.0 / RATE * math.tan(0.5 * cap), rel=0.01)


def test_upcoming_turn_and_the_end_of_the_route() -> None:
    route = RouteFollower(_mission([(1000.0, 0.0), (1000.0, 1000.0)]))
    route.update(_at(0.0, 0.0), 0.0)
    dist, course, side = route.upcoming_turn(_at(100.0, 0.0)) or (math.nan, math.nan, 0.0)
    assert side == -1.0  # east to north: a left turn
    # (waypoints placed on a flat-earth approximation: within a few metres)
    assert dist == pytest.approx(900.0 - route.mission.acceptance_of(0), abs=3.0)
    assert abs(math.remainder(course - NORTH, math.tau)) < 0.01
    route.update(_at(990.0, 0.0, t=50.0), 50.0)  # switched onto the last leg
    leg = route.leg_course
    assert route.active_index == 1 and leg is not None
    assert abs(math.remainder(leg - NORTH, math.tau)) < 0.05
    assert route.upcoming_turn(_at(990.0, 100.0, NORTH)) is None  # then it loiters
    looped = RouteFollower(_mission([(1000.0, 0.0), (1000.0, 1000.0)], loop=True))
    looped.update(_at(0.0, 0.0), 0.0)
    looped.update(_at(990.0, 0.0, t=50.0), 50.0)
    nxt = looped.upcoming_turn(_at(990.0, 100.0, NORTH))
    assert nxt is not None and nxt[1] == pytest.approx(math.pi, abs=0.01)  # back to 1


def _intent(**kw: object) -> object:
    args: dict[str, object] = dict(
        own=_at(0.0, 0.0, t=5.0), target_course=EAST, paced_course=EAST, speed=20.0,
        turn_limit=RATE, leg_course=EAST, cross_track=0.0, in_turn=False,
        upcoming=(200.0, NORTH), wind=None, limits=LIMITS)
    args.update(kw)
    return route_intent(**args)  # type: ignore[arg-type]


def test_on_the_leg_the_next_turn_is_announced_with_its_start_rate_and_end() -> None:
    intent = _intent()
    assert intent is not None and intent.turn is not None
    assert intent.t == 5.0 and intent.cmd_rate == 0.0 and intent.cmd_speed == 20.0
    assert intent.turn.t_start == pytest.approx(5.0 + 200.0 / 20.0)
    assert intent.turn.rate == pytest.approx(-RATE)  # east to north: left
    assert intent.turn.heading == pytest.approx(NORTH)
    far = _intent(upcoming=(20.0 * (MAX_TURN_IN_S + 1.0), NORTH))
    assert far is not None and far.turn is None  # more than the frame carries
    straight_on = _intent(upcoming=(200.0, EAST))
    assert straight_on is not None and straight_on.turn is None
    # in wind: the end heading is the air heading that flies the next leg
    wind = Wind(east=6.0, north=0.0)
    windy = _intent(wind=wind)
    assert windy is not None and windy.turn is not None
    assert windy.turn.heading == pytest.approx(air_targets(NORTH, 20.0, wind, LIMITS)[0])
    assert windy.turn.heading != pytest.approx(NORTH)


def test_a_fly_by_turn_under_way_and_what_is_not_announced() -> None:
    # switched onto the northbound leg, commanding 60 deg on the way round from east
    turning = _intent(leg_course=NORTH, target_course=math.radians(40.0),
                      paced_course=math.radians(60.0), in_turn=True, upcoming=None)
    assert turning is not None and turning.turn is not None
    assert turning.turn.t_start == 5.0 and turning.turn.rate == pytest.approx(-RATE)
    assert turning.cmd_rate == pytest.approx(-RATE)
    assert turning.turn.heading == pytest.approx(NORTH)
    # joining a leg from 40 m off it, or slewing onto a correction: nothing is foretold
    assert _intent(cross_track=40.0) is None
    assert _intent(target_course=EAST + 0.2) is None
    # no followers, no pacing: no rate to announce; garbage in, nothing out
    assert _intent(turn_limit=None) is None
    assert _intent(own=_at(math.nan, 0.0)) is None
    assert _intent(leg_course=None) is None


ROUTE = """version = 1
name = "one turn"
default_speed = 20.0
end = "loiter"

[home]
lat = 45.2700
lon = 27.9600
alt = 300.0

[[waypoints]]
lat = 45.2700
lon = 27.9727
alt = 300.0

[[waypoints]]
lat = 45.2790
lon = 27.9727
alt = 300.0
"""


def _fly(tmp: Path, intent: str) -> tuple[dict[int, dict[str, int]], dict[int, float], float]:
    """Point mass, a V of 3 whose leader's supervisor flies a route 1 km east, then north:
    per follower its intent counters and its slot error RMS through the turn, and the
    distance from the corner where the leader switched legs."""
    mission = tmp / "route.toml"
    mission.write_text(ROUTE)
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=80.0, start_error_m=0.0,
                                   join_s=0.0, mission_file=mission, leader_intent=intent)
    with Bench(sc) as bench:
        res = bench.run()
        counters = {i: dict(s.intents.counters) for i, s in bench.supervisors.items()
                    if i != bench.leader_id}
        lead = bench.supervisors[bench.leader_id]
        assert lead.route is not None
        switched = lead.route.passed[0]
    errs: dict[int, list[float]] = {i: [] for i in counters}
    for s in res.samples:
        if s.aircraft in errs and switched.t <= s.t <= switched.t + 35.0 \
                and not math.isnan(s.err_along):
            errs[s.aircraft].append(math.hypot(s.err_along, s.err_cross))
    rms = {i: math.sqrt(sum(e * e for e in v) / len(v)) for i, v in errs.items()}
    return counters, rms, switched.distance


def test_a_leader_on_a_route_announces_its_turn_and_is_believed(tmp_path: Path) -> None:
    on, rms_on, corner = _fly(tmp_path, "on")
    off, rms_off, _ = _fly(tmp_path, "off")
    assert corner > 100.0  # a fly-by: it started turning well before the corner
    for i in on:
        print(f"follower {i}: turn RMS {rms_on[i]:.2f} m with intent, {rms_off[i]:.2f} "
              f"without; {on[i]}")
        assert on[i].get("intent_pairs", 0) > 100
        assert on[i].get("intent_contradicted", 0) == 0
        assert off[i].get("intent_pairs", 0) == 0
        assert rms_on[i] < 0.95 * rms_off[i]


def test_the_leader_paces_its_turns_for_the_speed_it_flies(tmp_path: Path) -> None:
    """The formation's turn-rate limit depends on speed (outer slot under the top speed,
    inner above the stall margin); the survey planner sizes turnarounds at the mission's
    speed, so the leader must pace at it too, not at cruise: a V of 3 at 40 m turns at a
    different rate at 21.5 m/s than at 20."""
    from supervisor.formation.turns import leader_turn_limit

    mission = tmp_path / "fast.toml"
    mission.write_text(ROUTE.replace("default_speed = 20.0", "default_speed = 21.5"))
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=20.0, start_error_m=0.0,
                                   join_s=0.0, mission_file=mission)
    with Bench(sc) as bench:
        bench.run()
        lead = bench.supervisors[bench.leader_id]
        limits = lead.config.limits
        wind = lead._turn_limit_wind
        at_route = leader_turn_limit(bench.formation, limits, 21.5, wind)
        at_cruise = leader_turn_limit(bench.formation, limits, limits.cruise_speed, wind)
        assert at_route is not None and at_cruise is not None
        assert abs(at_route - at_cruise) > math.radians(0.5)  # the test can tell them apart
        assert lead._turn_limit == pytest.approx(at_route)


def _u_turn_route() -> RouteFollower:
    """East 1000 m, then a half circle of radius 150 m left (north) in 4 chords, then west:
    the survey planner's U-turn."""
    r, cx, cy = 150.0, 1000.0, 150.0
    arc = [(cx + r * math.sin(math.pi * k / 4), cy - r * math.cos(math.pi * k / 4))
           for k in range(1, 4)]
    return RouteFollower(_mission([(1000.0, 0.0), *arc, (1000.0, 300.0), (0.0, 300.0)]))


def test_a_u_turn_through_chords_is_announced_to_its_end() -> None:
    route = _u_turn_route()
    route.update(_at(0.0, 0.0), 0.0)
    nxt = route.upcoming_turn(_at(500.0, 0.0), RATE)
    assert nxt is not None
    # the turn at the lane's end goes on through the arc's chords onto the way back west,
    # to the left: 180 degrees away, where the short way would not say which
    assert abs(math.remainder(nxt[1] - 1.5 * math.pi, math.tau)) < 0.05 and nxt[2] == -1.0
    intent = _intent(upcoming=(200.0, nxt[1], nxt[2]))
    assert intent.turn is not None and intent.turn.rate < 0.0  # type: ignore[attr-defined]
    assert turn_to(math.pi, -1.0) == pytest.approx(-math.pi)
    assert turn_to(math.pi, 1.0) == pytest.approx(math.pi)
    assert turn_to(-0.1, 1.0) == 0.0  # passed it the short way: no turn round the clock
    # a route whose next leg is long enough to fly straight: that leg's course
    plain = RouteFollower(_mission([(1000.0, 0.0), (1000.0, 1000.0), (0.0, 1000.0)]))
    plain.update(_at(0.0, 0.0), 0.0)
    nxt = plain.upcoming_turn(_at(500.0, 0.0), RATE)
    assert nxt is not None and abs(math.remainder(nxt[1] - NORTH, math.tau)) < 0.01
    # and an S-bend (the next turn the other way) is not run together
    s_bend = RouteFollower(_mission([(1000.0, 0.0), (1040.0, 40.0), (1080.0, 0.0),
                                     (2000.0, 0.0)]))
    s_bend.update(_at(0.0, 0.0), 0.0)
    nxt = s_bend.upcoming_turn(_at(500.0, 0.0), RATE)
    assert nxt is not None and abs(math.remainder(nxt[1] - math.radians(45.0), math.tau)) < 0.05


def test_the_turn_under_way_through_chords_ends_on_the_way_back() -> None:
    route = _u_turn_route()
    route.update(_at(0.0, 0.0), 0.0)
    route.update(_at(990.0, 5.0, EAST, t=50.0), 50.0, turn_rate=RATE)  # onto the 1st chord
    assert route.active_index == 1
    end = route.turn_end_course(_at(990.0, 5.0, EAST, t=50.0), RATE, -1.0)
    assert end is not None and abs(math.remainder(end - 1.5 * math.pi, math.tau)) < 0.05
