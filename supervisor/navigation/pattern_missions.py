"""Missions from patterns: a survey of an area, an expanding square, an orbit, a racetrack.

Pure: each builder takes the area (or a centre), the formation, the airframe's limits and
the sensor, plans the pattern (:mod:`supervisor.navigation.survey`,
:mod:`supervisor.navigation.patterns`), and returns the mission file's tables, the
validated :class:`Mission` they load as, and the summary lines ``supervisor mission
survey|square|orbit|racetrack`` prints. A mission that would fail ``supervisor mission
check`` (a leg or a turn leaving the fence, an altitude outside its floor and ceiling) is
an error here, so nothing unflyable is written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import shapely
from shapely.geometry import LineString, Point, Polygon

from supervisor.errors import MissionError
from supervisor.formation.spec import FormationSpec
from supervisor.geodesy import LocalFrame
from supervisor.model import AircraftLimits
from supervisor.navigation.area import Area
from supervisor.navigation.checks import mission_problems
from supervisor.navigation.formation_pass import formation_turn_radius, sweep_of
from supervisor.navigation.geofence import BREACH_LOOKAHEAD_S
from supervisor.navigation.mission import parse_mission
from supervisor.navigation.mission_write import mission_data
from supervisor.navigation.patterns import expanding_square, orbit_radius, racetrack
from supervisor.navigation.plan import GeofenceSpec, Home, Mission, MissionFileError
from supervisor.navigation.sensor import Sensor
from supervisor.navigation.survey import SurveyPlan, plan_survey

#: Default clearance (m) between the outer slot's widest turn and a generated fence.
FENCE_MARGIN_M = 50.0


@dataclass(frozen=True)
class PatternMission:
    """A planned pattern: the mission file's tables, the mission, what to print."""

    data: dict[str, Any]
    mission: Mission
    summary: list[str]
    survey: SurveyPlan | None = None
    area: Polygon | None = None
    footprint: tuple[float, float] = (0.0, 0.0)
    extra: dict[str, float] = field(default_factory=dict)


def _fence_polygon(fence: GeofenceSpec, frame: LocalFrame) -> Polygon:
    pts = []
    for lat, lon in fence.polygon:
        e, n, _ = frame.to_enu(lat, lon, frame.alt0_m)
        pts.append((float(e), float(n)))
    return Polygon(pts)


def _check_alt(alt: float, floor: float | None, ceiling: float | None, src: str) -> None:
    if (floor is not None and alt < floor) or (ceiling is not None and alt > ceiling):
        lo = f"{floor:g}" if floor is not None else "-"
        hi = f"{ceiling:g}" if ceiling is not None else "-"
        raise MissionError(f"altitude {alt:g} m AMSL is outside the fence ({lo} .. {hi} m)",
                           src)


def _finish(data: dict[str, Any], src: str, limits: AircraftLimits) -> Mission:
    try:
        mission = parse_mission(data, src)
    except MissionFileError as exc:
        raise MissionError("; ".join(exc.problems)) from exc
    problems = mission_problems(mission, limits)
    if problems:
        raise MissionError(problems[0] + (f" (and {len(problems) - 1} more)"
                                          if len(problems) > 1 else ""))
    return mission


def survey_mission(area: Area, formation: FormationSpec | None, limits: AircraftLimits,
                   sensor: Sensor, alt_m: float, *, side_overlap: float = 0.2,
                   angle_deg: float | None = None, speed: float, wind_speed: float = 0.0,
                   lead_in: float | None = None, fence_margin: float = FENCE_MARGIN_M,
                   floor: float | None = None, ceiling: float | None = None,
                   out_name: str = "mission.toml", turns: str = "skip") -> PatternMission:
    """The survey of ``area`` by ``formation`` (None: one aircraft) flying ``alt_m`` AMSL;
    ``turns`` between close lanes: ``skip`` or ``bulb`` (``plan_survey``).

    The fence is the area's own (its file's ``[geofence]``) or, without one, the area
    grown by the outer slot's turn extent plus ``fence_margin``, with ``floor`` and
    ``ceiling``. Raises :class:`MissionError` naming the area file for every input the
    survey cannot be planned from (see :func:`supervisor.navigation.survey.plan_survey`).
    """
    src = area.source or "<area>"
    frame = area.frame()
    agl = alt_m - area.ground_alt_m
    try:
        across, along = sensor.footprint(agl)
        sweep = sweep_of(formation, limits, speed, across, wind_speed)
        poly = area.local_polygon(frame)
        plan = plan_survey(poly, sweep, side_overlap=side_overlap, angle_deg=angle_deg,
                           lead_in=lead_in, footprint_along=along, start=(0.0, 0.0),
                           turns=turns)
    except MissionError as exc:
        raise MissionError(str(exc), src) from exc
    if area.geofence is not None:
        fence_spec = area.geofence
        fpoly = _fence_polygon(fence_spec, frame)
        floor_, ceiling_ = fence_spec.floor_m, fence_spec.ceiling_m
    else:
        # the supervisor predicts breaches BREACH_LOOKAHEAD_S ahead on a straight or
        # steady turn: leave that much flight beyond every waypoint it turns at
        ahead = speed * BREACH_LOOKAHEAD_S
        flown = LineString([(0.0, 0.0), *plan.route()]).buffer(sweep.outer + ahead)
        # room at home to join up at the start and to loiter at the end
        base = Point(0.0, 0.0).buffer(2.0 * sweep.turn_radius + sweep.outer)
        fpoly = shapely.union_all([poly, flown, base]).convex_hull.buffer(fence_margin,
                                                                     join_style="mitre")
        fpoly = shapely.simplify(fpoly, 1.0)
        floor_, ceiling_ = floor, ceiling
    _check_alt(alt_m, floor_, ceiling_, src)
    flown = LineString([(0.0, 0.0), *plan.route(), (0.0, 0.0)]).buffer(max(sweep.outer, 1.0))
    if not fpoly.buffer(1.0).contains(flown):
        raise MissionError(f"the formation's route and turns (its outer slot {sweep.outer:.0f} "
                           "m out) leave the geofence", src)
    fence_xy = list(fpoly.exterior.coords)[:-1]
    data = mission_data(area.home, frame, plan.route(), alt_m,
                        name=f"survey of {area.name or src}", speed=speed, end="return_home",
                        loiter=(math.ceil(sweep.turn_radius / 10.0) * 10.0, "cw"),
                        fence=fence_xy, floor=floor_, ceiling=ceiling_)
    mission = _finish(data, out_name, limits)
    n = sweep.count
    length = plan.length()
    t_f = length / speed
    summary = [
        f"area {area.name or src}: {poly.area / 1e4:.1f} ha; {sensor.describe(agl)}",
        f"formation of {n}: swath {sweep.width:.0f} m, turn radius {sweep.turn_radius:.0f} m "
        f"at {speed:g} m/s (outer slot {sweep.turn_radius + sweep.outer:.0f} m)",
        f"lanes: course {plan.angle_deg:.0f} deg, spacing {plan.lane_spacing:.0f} m, "
        f"{len(plan.passes)} passes in {plan.cells} cell(s), "
        + (f"skipping up to {plan.skip - 1} lane(s)" if plan.turns == "skip" else
           "bulb turns between close lanes")
        + f", lead-in {plan.lead_in:.0f} m",
    ]
    extra = {"time_s": t_f}
    try:
        single = plan_survey(poly, sweep_of(None, limits, speed, across, wind_speed),
                             side_overlap=side_overlap, angle_deg=angle_deg,
                             footprint_along=along)
    except MissionError as exc:
        summary.append(f"route {length / 1000:.2f} km, {t_f / 60:.1f} min; one aircraft "
                       f"could not fly it: {exc}")
    else:
        t_1 = single.length() / speed
        # the formation's own turns, transits, lead-ins and run-outs: its route less its
        # lanes over the area
        t_turns = (length - plan.lane_length()) / speed
        extra["single_time_s"] = t_1
        extra["turn_overhead_s"] = t_turns
        summary.append(
            f"route {length / 1000:.2f} km, {t_f / 60:.1f} min; one aircraft: "
            f"{len(single.passes)} passes, {single.length() / 1000:.2f} km, "
            f"{t_1 / 60:.1f} min (1/{n} of it: {t_1 / n / 60:.1f} min; with the "
            f"formation's {t_turns / 60:.1f} min of turns, transits and lead-ins: "
            f"{(t_1 / n + t_turns) / 60:.1f} min)")
    return PatternMission(data, mission, summary, plan, poly, (across, along), extra)


def _centre_xy(frame: LocalFrame, centre: tuple[float, float]) -> tuple[float, float]:
    e, n, _ = frame.to_enu(centre[0], centre[1], frame.alt0_m)
    return float(e), float(n)


def _fence_around(points: list[tuple[float, float]], grow: float) -> list[tuple[float, float]]:
    g = shapely.MultiPoint(points).convex_hull.buffer(grow, join_style="mitre")
    return list(shapely.simplify(g, 1.0).exterior.coords)[:-1]


def square_mission(home: Home, centre: tuple[float, float], formation: FormationSpec | None,
                   limits: AircraftLimits, sensor: Sensor, alt_m: float, *, legs: int,
                   wind_from_deg: float, speed: float, wind_speed: float = 0.0,
                   side_overlap: float = 0.2, spacing: float | None = None,
                   fence_margin: float = FENCE_MARGIN_M, floor: float | None = None,
                   ceiling: float | None = None, out_name: str = "mission.toml"
                   ) -> PatternMission:
    """An expanding-square search about ``centre`` (lat, lon), first leg into the wind;
    track spacing from the formation's swath less the overlap unless ``spacing`` is
    given."""
    frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_m)
    across, _ = sensor.footprint(alt_m - home.alt_m)
    sweep = sweep_of(formation, limits, speed, across, wind_speed)
    d = spacing if spacing is not None else sweep.width - side_overlap * sweep.footprint
    pts = expanding_square(_centre_xy(frame, centre), d, legs, wind_from_deg,
                           sweep.turn_radius)
    _check_alt(alt_m, floor, ceiling, "--alt")
    fence = _fence_around([*pts, (0.0, 0.0)], sweep.turn_radius + sweep.outer + sweep.width
                          + speed * BREACH_LOOKAHEAD_S + fence_margin)
    data = mission_data(home, frame, pts, alt_m, name="expanding square", speed=speed,
                        end="return_home", fence=fence, floor=floor, ceiling=ceiling)
    mission = _finish(data, out_name, limits)
    summary = [f"expanding square: {legs} legs, track spacing {d:.0f} m, first leg "
               f"{wind_from_deg % 360:.0f} deg (into the wind), turn radius "
               f"{sweep.turn_radius:.0f} m"]
    return PatternMission(data, mission, summary, footprint=(across, across))


def orbit_mission(home: Home, centre: tuple[float, float], formation: FormationSpec | None,
                  limits: AircraftLimits, alt_m: float, *, radius: float | None, speed: float,
                  clockwise: bool = True, wind_speed: float = 0.0,
                  fence_margin: float = FENCE_MARGIN_M, floor: float | None = None,
                  ceiling: float | None = None, out_name: str = "mission.toml"
                  ) -> PatternMission:
    """An orbit of ``centre``: one waypoint there and the mission's end loiter at
    ``radius`` (at least the formation's turn radius), flown by the loiter guidance."""
    frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_m)
    r_turn = formation_turn_radius(formation, limits, speed, wind_speed)
    r = orbit_radius(radius, r_turn)
    c = _centre_xy(frame, centre)
    _check_alt(alt_m, floor, ceiling, "--alt")
    outer = max((abs(formation.slot_geometry(d.name).cross) for d in formation.followers()),
                default=0.0) if formation else 0.0
    fence = _fence_around([(0.0, 0.0), c], r + outer + speed * BREACH_LOOKAHEAD_S
                          + fence_margin)
    data = mission_data(home, frame, [c], alt_m, name="orbit", speed=speed, end="loiter",
                        loiter=(r, "cw" if clockwise else "ccw"), fence=fence, floor=floor,
                        ceiling=ceiling)
    mission = _finish(data, out_name, limits)
    summary = [f"orbit: radius {r:.0f} m {'cw' if clockwise else 'ccw'} (formation turn "
               f"radius {r_turn:.0f} m), {2 * math.pi * r / speed:.0f} s a lap"]
    return PatternMission(data, mission, summary)


def racetrack_mission(home: Home, centre: tuple[float, float],
                      formation: FormationSpec | None, limits: AircraftLimits, alt_m: float,
                      *, course_deg: float, length: float, radius: float | None,
                      speed: float, clockwise: bool = True, wind_speed: float = 0.0,
                      fence_margin: float = FENCE_MARGIN_M, floor: float | None = None,
                      ceiling: float | None = None, out_name: str = "mission.toml"
                      ) -> PatternMission:
    """A racetrack about ``centre`` (a looped route)."""
    frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_m)
    r_turn = formation_turn_radius(formation, limits, speed, wind_speed)
    r = orbit_radius(radius, r_turn)
    pts = racetrack(_centre_xy(frame, centre), course_deg, length, r, r_turn, clockwise)
    _check_alt(alt_m, floor, ceiling, "--alt")
    outer = max((abs(formation.slot_geometry(d.name).cross) for d in formation.followers()),
                default=0.0) if formation else 0.0
    fence = _fence_around([*pts, (0.0, 0.0)], outer + speed * BREACH_LOOKAHEAD_S
                          + fence_margin)
    data = mission_data(home, frame, pts, alt_m, name="racetrack", speed=speed, loop=True,
                        fence=fence, floor=floor, ceiling=ceiling)
    mission = _finish(data, out_name, limits)
    summary = [f"racetrack: {length:.0f} m straights on {course_deg % 360:.0f} deg, turn "
               f"radius {r:.0f} m (formation {r_turn:.0f} m)"]
    return PatternMission(data, mission, summary)
