"""MAVLink mission items to and from the supervisor's :class:`Mission` (the leader's route).

Upload: the items a ground station sent become a QGroundControl-plan document and go through
:func:`supervisor.navigation.qgc.parse_qgc_plan`, the loader of ``.plan`` files, so an
uploaded route is checked exactly like a mission file (commands, frames, coordinates,
altitude range, duplicates, range from home); the route must then stay inside the current
mission's geofence (:meth:`Geofence.check_route`). What the route keeps from the mission it
replaces: home, the geofence, loiter defaults, rally points, acceptance radius and default
speed. The uploaded route is flown as drawn: ``loop`` is off (MAVLink expresses a loop with
``DO_JUMP``, which the loader refuses), its end comes from its last item (``NAV_LAND``,
``NAV_RETURN_TO_LAUNCH``, else loiter at the last waypoint).

Download: each waypoint is a ``NAV_WAYPOINT`` in ``MAV_FRAME_GLOBAL`` (altitude AMSL),
``param2`` its own acceptance radius (0: the mission's), preceded by ``DO_CHANGE_SPEED``
where its speed differs from the previous; the last is ``NAV_LAND`` for ``end = "land"``,
followed by ``NAV_RETURN_TO_LAUNCH`` for ``end = "return_home"``. Downloaded and uploaded
again, a route without a loop comes back the same.

The fence and rally lists (mission types FENCE and RALLY): :func:`fence_items` /
:func:`fence_from_items` (one inclusion polygon, or a circle made a 72-gon, checked against
home and the route, floor and ceiling kept) and :func:`rally_items` /
:func:`rally_from_items` (inside the fence, above home). Pure functions.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import common as mav

from supervisor.errors import MissionError
from supervisor.geodesy import LocalFrame
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.plan import ALT_RANGE_M, GeofenceSpec, Home, Mission, MissionFileError
from supervisor.navigation.qgc import (
    CIRCLE_VERTICES,
    DO_CHANGE_SPEED,
    NAV_LAND,
    NAV_RETURN_TO_LAUNCH,
    NAV_WAYPOINT,
    parse_qgc_plan,
)

#: Items one upload may have at most (a small UAV's route; 10^4 is refused at MISSION_COUNT).
#: The whole route is checked in the tick that takes its last item: 200 waypoints against a
#: 72-vertex fence take about 50 ms here (benchmarks/bench_gcs_mission.py).
MAX_ITEMS = 200
#: Frames the loader takes (``MAV_FRAME_GLOBAL*``, AMSL or relative to home).
FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT,
                    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
#: Where uploaded routes say they come from (mission problems start with it).
SOURCE = "MAVLink upload"
#: Where uploaded fences and rally points say they come from.
FENCE_SOURCE = "fence upload"
RALLY_SOURCE = "rally upload"
#: The fence and rally mission items (``MAV_CMD_NAV_FENCE_*``, ``MAV_CMD_NAV_RALLY_POINT``).
FENCE_RETURN = mav.MAV_CMD_NAV_FENCE_RETURN_POINT  # 5000
FENCE_VERTEX = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION  # 5001
FENCE_VERTEX_EXCLUSION = mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION  # 5002
FENCE_CIRCLE = mav.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION  # 5003
FENCE_CIRCLE_EXCLUSION = mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION  # 5004
RALLY_POINT = mav.MAV_CMD_NAV_RALLY_POINT  # 5100
#: Fence items one upload may have at most: the polygon check is O(n^2), all in the tick of
#: the last item (100 vertices about 65 ms here, 72, a QGroundControl circle, 35 ms).
MAX_FENCE_ITEMS = 100
#: A circle fence's radius may be at most this (m): the mission's range from home.
MAX_FENCE_RADIUS_M = 100_000.0
#: Commands whose x/y are a position (checked as each item arrives).
POSITIONED = frozenset({NAV_WAYPOINT, NAV_LAND, FENCE_RETURN, FENCE_VERTEX,
                        FENCE_VERTEX_EXCLUSION, FENCE_CIRCLE, FENCE_CIRCLE_EXCLUSION,
                        RALLY_POINT})
#: A rally point is where a return home goes, flown at the rally point's altitude: at least
#: this high above home (m), so that one at ground level is refused, not flown into.
MIN_RALLY_HEIGHT_M = 30.0


@dataclass(frozen=True, slots=True)
class Item:
    """One mission item, whether it came as MISSION_ITEM (degrees) or MISSION_ITEM_INT
    (degrees * 1e7): latitude and longitude in degrees, ``z`` in metres."""

    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat_deg: float
    lon_deg: float
    z: float


def item_from_message(msg: Any) -> Item:
    """The :class:`Item` a MISSION_ITEM_INT or MISSION_ITEM carries."""
    scale = 1e-7 if msg.get_type() == "MISSION_ITEM_INT" else 1.0
    return Item(int(msg.seq), int(msg.frame), int(msg.command),
                (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
                float(msg.x) * scale, float(msg.y) * scale, float(msg.z))


def item_problem(item: Item) -> tuple[int, str] | None:
    """What is wrong with one item on its own (MAV_MISSION_RESULT and why), found as it
    arrives so a hopeless upload stops at once; None when the route checks must decide."""
    where = f"item {item.seq}"
    if item.frame not in FRAMES and item.command in POSITIONED:
        return (mav.MAV_MISSION_UNSUPPORTED_FRAME,
                f"{where}: frame {item.frame} not supported (global AMSL or relative)")
    if item.command in POSITIONED:
        if not (math.isfinite(item.lat_deg) and -90.0 <= item.lat_deg <= 90.0):
            return mav.MAV_MISSION_INVALID_PARAM5_X, f"{where}: latitude {item.lat_deg:g}"
        if not (math.isfinite(item.lon_deg) and -180.0 <= item.lon_deg <= 180.0):
            return mav.MAV_MISSION_INVALID_PARAM6_Y, f"{where}: longitude {item.lon_deg:g}"
        if not math.isfinite(item.z):
            return mav.MAV_MISSION_INVALID_PARAM7, f"{where}: altitude {item.z:g}"
    return None


def route_from_items(items: list[Item], current: Mission | None, home: Home) -> Mission:
    """The route ``items`` describe, replacing ``current``'s (None: there is none yet, the
    new mission gets ``home`` and defaults). Raises :class:`MissionFileError` with every
    problem, each ``MAVLink upload: mission.items[3] (QGC item 4): why``."""
    doc = {"fileType": "Plan", "version": 1, "mission": {
        "plannedHomePosition": [home.lat_deg, home.lon_deg, home.alt_m],
        "items": [{"type": "SimpleItem", "command": it.command, "frame": it.frame,
                   "params": [*it.params, it.lat_deg, it.lon_deg, it.z]} for it in items]}}
    parsed = parse_qgc_plan(doc, SOURCE)
    if current is None:
        return parsed
    route = replace(current, waypoints=parsed.waypoints, end=parsed.end, loop=False,
                    notes=parsed.notes, source=SOURCE, start_time_gps_s=None)
    fence = _fence(route.geofence, route.home) if route.geofence is not None else None
    if fence is not None:
        problems = fence.check_route(route)
        if problems:
            raise MissionFileError([f"{SOURCE}: {p}" for p in problems])
    return route


@functools.lru_cache(maxsize=4)
def _fence(spec: GeofenceSpec, home: Home) -> Geofence:
    """The fence ``spec`` in the frame at ``home``, built (and its polygon checked: O(n^2),
    most of the cost of checking a short route) once for all uploads to one mission."""
    frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_m)
    return Geofence.from_latlon(spec.polygon, frame, spec.floor_m, spec.ceiling_m)


def prepare(mission: Mission | None) -> None:
    """Build the fence a route replacing ``mission``'s is checked against (at the start of
    an upload, so that the tick of its last item has only the route to check)."""
    if mission is not None and mission.geofence is not None:
        _fence(mission.geofence, mission.home)


def items_of(mission: Mission | None) -> list[Item]:
    """The route of ``mission`` as mission items (see the module's docstring)."""
    if mission is None:
        return []
    out: list[Item] = []
    speed: float | None = None
    last = len(mission.waypoints) - 1
    for i, wp in enumerate(mission.waypoints):
        if wp.speed is not None and wp.speed != speed:
            out.append(Item(len(out), mav.MAV_FRAME_MISSION, DO_CHANGE_SPEED,
                            (1.0, wp.speed, -1.0, 0.0), 0.0, 0.0, 0.0))
            speed = wp.speed
        cmd = NAV_LAND if i == last and mission.end == "land" else NAV_WAYPOINT
        acc = (wp.acceptance_radius or 0.0) if cmd == NAV_WAYPOINT else 0.0
        out.append(Item(len(out), mav.MAV_FRAME_GLOBAL, cmd, (0.0, acc, 0.0, math.nan),
                        wp.lat_deg, wp.lon_deg, wp.alt_m))
    if mission.end == "return_home":
        out.append(Item(len(out), mav.MAV_FRAME_MISSION, NAV_RETURN_TO_LAUNCH,
                        (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0))
    return out


def waypoint_seqs(items: list[Item]) -> list[int]:
    """The item sequence number of each waypoint of the route (for MISSION_CURRENT)."""
    return [it.seq for it in items if it.command in (NAV_WAYPOINT, NAV_LAND)]


def item_message(item: Item, target_system: int, target_component: int,
                 as_int: bool = True, mission_type: int = mav.MAV_MISSION_TYPE_MISSION) -> Any:
    """MISSION_ITEM_INT (or, for a MISSION_REQUEST, MISSION_ITEM) of ``item``, an item of
    the ``mission_type`` list (route, fence or rally points)."""
    if as_int:
        return mav.MAVLink_mission_item_int_message(
            target_system, target_component, item.seq, item.frame, item.command, 0, 1,
            *item.params, round(item.lat_deg * 1e7), round(item.lon_deg * 1e7),
            item.z, mission_type)
    return mav.MAVLink_mission_item_message(
        target_system, target_component, item.seq, item.frame, item.command, 0, 1,
        *item.params, item.lat_deg, item.lon_deg, item.z, mission_type)


# -- the fence and the rally points ----------------------------------------------------
def fence_items(mission: Mission | None) -> list[Item]:
    """The mission's geofence as the fence protocol's items: one
    ``NAV_FENCE_POLYGON_VERTEX_INCLUSION`` per vertex, ``param1`` the vertex count (the
    polygon is kept as a polygon: a circle fence of a ``.plan`` was imported as a 72-gon, so
    it comes back as one). Floor and ceiling have no fence item: they stay the mission's."""
    if mission is None or mission.geofence is None:
        return []
    ring = list(mission.geofence.polygon)
    if len(ring) > 1 and ring[0] == ring[-1]:
        ring.pop()  # a closing vertex is implied by the protocol
    n = float(len(ring))
    return [Item(k, mav.MAV_FRAME_GLOBAL, FENCE_VERTEX, (n, 0.0, 0.0, 0.0), lat, lon, 0.0)
            for k, (lat, lon) in enumerate(ring)]


def rally_items(mission: Mission | None, home: Home | None) -> list[Item]:
    """The rally points (``NAV_RALLY_POINT``, AMSL) a return home goes to; without any, home
    itself in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` at 0 m (a return home with no rally point
    goes home, at the failsafe's altitude); nothing when home is not known."""
    points = mission.rally_points if mission is not None else ()
    if points:
        return [Item(k, mav.MAV_FRAME_GLOBAL, RALLY_POINT, (0.0, 0.0, 0.0, 0.0), lat, lon, alt)
                for k, (lat, lon, alt) in enumerate(points)]
    if home is None:
        return []
    return [Item(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, RALLY_POINT, (0.0, 0.0, 0.0, 0.0),
                 home.lat_deg, home.lon_deg, 0.0)]


def _circle(lat: float, lon: float, radius: float) -> tuple[tuple[float, float], ...]:
    """A circle fence as the polygon the ``.plan`` loader makes of one (a 72-gon)."""
    fr = LocalFrame(lat, lon, 0.0)
    ring = []
    for j in range(CIRCLE_VERTICES):
        a = 2.0 * math.pi * j / CIRCLE_VERTICES
        rlat, rlon, _ = fr.to_lla(radius * math.sin(a), radius * math.cos(a), 0.0)
        ring.append((float(rlat), float(rlon)))
    return tuple(ring)


def fence_spec(items: list[Item], current: Mission) -> GeofenceSpec:
    """The geofence ``items`` describe, to replace ``current``'s: one inclusion polygon
    (``param1`` of each vertex its vertex count) or one inclusion circle (``param1`` the
    radius, made a 72-gon as a ``.plan``'s is), keeping the current floor and ceiling; not
    yet checked against anything (:func:`check_fence`). Raises :class:`MissionFileError`
    with every problem, each ``fence upload: why``."""
    problems: list[str] = []
    other = sorted({it.command for it in items if it.command not in (FENCE_VERTEX,
                                                                      FENCE_CIRCLE)})
    if other:
        problems.append(f"commands {', '.join(map(str, other))} not supported (only one "
                        "inclusion polygon or circle: no exclusion zones, no return point)")
    vertices = [it for it in items if it.command == FENCE_VERTEX]
    circles = [it for it in items if it.command == FENCE_CIRCLE]
    polygon: tuple[tuple[float, float], ...] = ()
    if (vertices and circles) or len(circles) > 1:
        problems.append("more than one inclusion fence (only one is supported)")
    elif circles:
        c = circles[0]
        if not (math.isfinite(c.params[0]) and 0.0 < c.params[0] <= MAX_FENCE_RADIUS_M):
            problems.append(f"item {c.seq}: circle radius {c.params[0]:g} m is not in "
                            f"(0, {MAX_FENCE_RADIUS_M:g}]")
        else:
            polygon = _circle(c.lat_deg, c.lon_deg, c.params[0])
    elif vertices:
        counts = {it.params[0] for it in vertices}
        if counts != {float(len(vertices))}:
            problems.append(f"param1 (vertex count) {', '.join(f'{c:g}' for c in sorted(counts))} "
                            f"is not the {len(vertices)} vertices sent (only one polygon)")
        polygon = tuple((it.lat_deg, it.lon_deg) for it in vertices)
    else:
        problems.append("no fence items (clearing the fence is refused)")
    if problems:
        raise MissionFileError([f"{FENCE_SOURCE}: {p}" for p in problems])
    old = current.geofence
    return GeofenceSpec(polygon, old.floor_m if old else None, old.ceiling_m if old else None)


def check_fence(spec: GeofenceSpec, mission: Mission) -> None:
    """Raise :class:`MissionFileError` (each problem ``fence upload: why``) unless ``spec``
    is a simple polygon of at least 3 vertices with ``mission``'s home and whole route
    (waypoints, legs, the end's loiter circle: :meth:`Geofence.check_route`) inside it."""
    problems: list[str] = []
    try:
        fence = Geofence.from_latlon(spec.polygon, mission.frame(), spec.floor_m,
                                     spec.ceiling_m)
    except MissionError as exc:
        problems.extend(str(exc).split("; "))
    else:
        hx, hy = mission.home_xy()
        if not fence.contains_xy(hx, hy):
            problems.append("home is outside it")
        problems.extend(f"the current route's {p}" for p in
                        fence.check_route(replace(mission, geofence=spec)))
    if problems:
        raise MissionFileError([f"{FENCE_SOURCE}: {p}" for p in problems])


def fence_from_items(items: list[Item], current: Mission) -> GeofenceSpec:
    """The geofence an upload's ``items`` describe (:func:`fence_spec`), checked against
    ``current``'s home and route (:func:`check_fence`)."""
    spec = fence_spec(items, current)
    check_fence(spec, current)
    return spec


def rally_from_items(items: list[Item], current: Mission,
                     home: Home) -> tuple[tuple[float, float, float], ...]:
    """The rally points ``items`` describe (AMSL), to replace ``current``'s: each a
    ``NAV_RALLY_POINT`` at least ``MIN_RALLY_HEIGHT_M`` above home, in the altitude range,
    inside the current geofence and between its floor and ceiling. Exactly home at 0 m
    above it (what a download without rally points gives) means no rally points. Raises
    :class:`MissionFileError` with every problem, each ``rally upload: item 2: why``."""
    relative = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
    if (len(items) == 1 and items[0].frame in relative and items[0].z == 0.0
            and abs(items[0].lat_deg - home.lat_deg) <= 1.5e-7  # degE7 rounding: 1 cm
            and abs(items[0].lon_deg - home.lon_deg) <= 1.5e-7):
        return ()
    problems: list[str] = []
    fence = (Geofence.from_latlon(current.geofence.polygon, current.frame(),
                                  current.geofence.floor_m, current.geofence.ceiling_m)
             if current.geofence is not None else None)
    points: list[tuple[float, float, float]] = []
    for it in items:
        where = f"item {it.seq}"
        if it.command != RALLY_POINT:
            problems.append(f"{where}: command {it.command} is not a rally point (5100)")
            continue
        alt = it.z + (home.alt_m if it.frame in relative else 0.0)
        if not ALT_RANGE_M[0] <= alt <= ALT_RANGE_M[1]:
            problems.append(f"{where}: altitude {alt:g} m AMSL is out of range "
                            f"[{ALT_RANGE_M[0]:g}, {ALT_RANGE_M[1]:g}]")
        elif alt < home.alt_m + MIN_RALLY_HEIGHT_M:
            problems.append(f"{where}: altitude {alt - home.alt_m:.0f} m above home is below "
                            f"{MIN_RALLY_HEIGHT_M:.0f} m")
        if fence is not None:
            e, n, _ = current.frame().to_enu(it.lat_deg, it.lon_deg, fence.alt0_m)
            if not fence.contains_xy(float(e), float(n)):
                problems.append(f"{where}: outside the geofence")
            why = fence.altitude_violation(alt)
            if why is not None:
                problems.append(f"{where}: altitude {alt:.0f} m is {why}")
        points.append((it.lat_deg, it.lon_deg, alt))
    if problems:
        raise MissionFileError([f"{RALLY_SOURCE}: {p}" for p in problems])
    return tuple(points)
