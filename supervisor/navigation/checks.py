"""Flyability checks of a loaded mission against an airframe's limits and its geofence.

The loaders reject what is malformed; these checks find what is well-formed but will not be
flown as drawn: a leg crossing the fence, a speed the guidance would clamp, a waypoint so
close to the previous one that it is accepted on arrival, a climb steeper than the airframe
can fly. ``supervisor mission check`` prints them; a mission with any is not fit to fly.
"""

from __future__ import annotations

import math

from supervisor.model import AircraftLimits
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.plan import Mission


def mission_problems(mission: Mission, limits: AircraftLimits | None = None) -> list[str]:
    """Every flyability problem of ``mission``, one line each, prefixed by its source file."""
    lim = limits or AircraftLimits()
    src = mission.source or "<mission>"
    out: list[str] = []
    for i, wp in enumerate(mission.waypoints):
        v = wp.speed if wp.speed is not None else mission.default_speed
        field = f"waypoints[{i}].speed" if wp.speed is not None else "default_speed"
        if v is not None and not lim.min_speed <= v <= lim.max_speed:
            out.append(f"{src}: {field}: {v:g} m/s is outside the airframe's "
                       f"{lim.min_speed:g}..{lim.max_speed:g} m/s (would be clamped)")
    pts = mission.local_points()
    pairs = [(i - 1, i) for i in range(1, len(pts))]
    if mission.loop and len(pts) > 1:
        pairs.append((len(pts) - 1, 0))
    for a, b in pairs:
        leg = math.hypot(pts[b][0] - pts[a][0], pts[b][1] - pts[a][1])
        acc = mission.acceptance_of(b)
        if leg <= acc:
            out.append(f"{src}: waypoints[{b}]: only {leg:.0f} m from waypoints[{a}], inside "
                       f"its acceptance radius {acc:g} m (reached on arrival)")
        dz = mission.waypoints[b].alt_m - mission.waypoints[a].alt_m
        v = mission.speed_of(b, lim)
        rate = lim.max_climb_rate if dz > 0 else lim.max_sink_rate
        if leg > 0 and abs(dz) > 0 and abs(dz) / leg > rate / v:
            out.append(f"{src}: leg waypoints[{a}] -> waypoints[{b}]: {abs(dz):.0f} m "
                       f"{'climb' if dz > 0 else 'descent'} over {leg:.0f} m needs "
                       f"{abs(dz) / leg * v:.1f} m/s at {v:g} m/s (limit {rate:g} m/s)")
    fence = Geofence.from_mission(mission)
    if fence is not None:
        out.extend(f"{src}: {p}" for p in fence.check_route(mission))
    return out
