"""Checks every mission loader shares: duplicates, range from home, a usable fence."""

from __future__ import annotations

import math

from supervisor.errors import MissionError
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.plan import (
    ALT_RANGE_M,
    DUPLICATE_DISTANCE_M,
    MAX_RANGE_M,
    Mission,
    Problems,
)


def validate_mission(mission: Mission) -> None:
    """Checks shared by every loader: duplicates, range from home, a usable fence.

    Raises :class:`MissionFileError` listing every problem (``FILE: waypoints[3]: why``).
    """
    p = Problems(mission.source or "<mission>")
    if not mission.waypoints:
        p.add("waypoints", "needs at least 1 waypoint")
        p.raise_if_any()
    frame = mission.frame()
    pts = mission.local_points(frame)
    for i, (x, y, _) in enumerate(pts):
        alt = mission.waypoints[i].alt_m
        if not (math.isfinite(alt) and ALT_RANGE_M[0] <= alt <= ALT_RANGE_M[1]):
            p.add(f"waypoints[{i}]", f"altitude {alt:g} m AMSL is out of range "
                                     f"[{ALT_RANGE_M[0]:g}, {ALT_RANGE_M[1]:g}]")
        rng = math.hypot(x, y)
        if rng > MAX_RANGE_M:
            p.add(f"waypoints[{i}]", f"is {rng / 1000:.0f} km from home (more than "
                                     f"{MAX_RANGE_M / 1000:.0f} km)")
        if i > 0:
            d = math.hypot(x - pts[i - 1][0], y - pts[i - 1][1])
            if d < DUPLICATE_DISTANCE_M:
                p.add(f"waypoints[{i}]", f"same position as waypoints[{i - 1}] ({d:.2f} m apart)")
    if mission.loop and len(pts) > 1:
        d = math.hypot(pts[-1][0] - pts[0][0], pts[-1][1] - pts[0][1])
        if d < DUPLICATE_DISTANCE_M:
            p.add(f"waypoints[{len(pts) - 1}]", "same position as waypoints[0]; loop = true "
                                                "closes the route by itself")
    if mission.loop and len(pts) < 2:
        p.add("loop", "a looped route needs at least 2 waypoints")
    if mission.geofence is not None:
        try:
            Geofence.from_mission(mission, frame)
        except MissionError as exc:
            for why in str(exc).split("; "):
                p.add("geofence", why.removeprefix("geofence "))
    p.raise_if_any()
