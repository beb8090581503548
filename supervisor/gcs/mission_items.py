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
again, a route without a loop comes back the same. Pure functions.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any

from pymavlink.dialects.v20 import common as mav

from supervisor.geodesy import LocalFrame
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.plan import GeofenceSpec, Home, Mission, MissionFileError
from supervisor.navigation.qgc import (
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
    if item.frame not in FRAMES and item.command in (NAV_WAYPOINT, NAV_LAND):
        return (mav.MAV_MISSION_UNSUPPORTED_FRAME,
                f"{where}: frame {item.frame} not supported (global AMSL or relative)")
    if item.command in (NAV_WAYPOINT, NAV_LAND):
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
                 as_int: bool = True) -> Any:
    """MISSION_ITEM_INT (or, for a MISSION_REQUEST, MISSION_ITEM) of ``item``."""
    if as_int:
        return mav.MAVLink_mission_item_int_message(
            target_system, target_component, item.seq, item.frame, item.command, 0, 1,
            *item.params, round(item.lat_deg * 1e7), round(item.lon_deg * 1e7),
            item.z, mav.MAV_MISSION_TYPE_MISSION)
    return mav.MAVLink_mission_item_message(
        target_system, target_component, item.seq, item.frame, item.command, 0, 1,
        *item.params, item.lat_deg, item.lon_deg, item.z, mav.MAV_MISSION_TYPE_MISSION)
