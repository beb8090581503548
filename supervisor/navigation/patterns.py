"""Search and loiter patterns for a formation: expanding square, orbit, racetrack.

Pure geometry in the mission's local ENU frame (metres, x east, y north); courses are
degrees clockwise from north. Every pattern checks its turns against the formation's turn
radius (the leader's radius at the formation's turn-rate limit,
:func:`supervisor.navigation.formation_pass.formation_turn_radius`), since a pattern drawn
tighter than the formation can fly is flown as something else.
"""

from __future__ import annotations

import math

from supervisor.errors import MissionError


def _finite_positive(name: str, v: float) -> float:
    if not (math.isfinite(v) and v > 0.0):
        raise MissionError(f"{name} must be > 0 m, not {v!r}")
    return v


def expanding_square(centre: tuple[float, float], spacing: float, legs: int,
                     wind_from_deg: float, turn_radius: float
                     ) -> list[tuple[float, float]]:
    """The waypoints (x, y) of an expanding-square search about ``centre``.

    The first leg flies *into* the wind (course ``wind_from_deg``), so the aircraft makes
    its slowest ground speed where the square is smallest; legs of ``spacing``, ``spacing``,
    ``2 spacing``, ``2 spacing``, ... turning right (the IAMSAR convention). ``spacing``
    is the track spacing: the formation's lane spacing for the sensor. A formation needs
    about two turn radii between successive 90-degree turns, so a spacing under
    ``2 * turn_radius`` is rejected (:class:`MissionError`).
    """
    _finite_positive("track spacing", spacing)
    _finite_positive("turn radius", turn_radius)
    if isinstance(legs, bool) or not isinstance(legs, int) or legs < 2:
        raise MissionError(f"an expanding square needs at least 2 legs, not {legs!r}")
    if not math.isfinite(wind_from_deg):
        raise MissionError(f"wind direction must be finite, not {wind_from_deg!r}")
    if spacing < 2.0 * turn_radius:
        raise MissionError(
            f"track spacing {spacing:.0f} m is shorter than the {2 * turn_radius:.0f} m the "
            f"formation needs between two turns (turn radius {turn_radius:.0f} m): widen "
            f"the spacing or fly a tighter formation")
    x, y = centre
    out = [(x, y)]
    course = math.radians(wind_from_deg)
    for k in range(legs):
        length = spacing * (k // 2 + 1)
        x += length * math.sin(course)
        y += length * math.cos(course)
        out.append((x, y))
        course += math.pi / 2.0
    return out


def orbit_radius(radius: float | None, turn_radius: float) -> float:
    """The orbit radius to fly: ``radius`` (default: the formation's turn radius, rounded
    up to 10 m); raises :class:`MissionError` for one tighter than the formation flies."""
    _finite_positive("turn radius", turn_radius)
    if radius is None:
        return math.ceil(turn_radius / 10.0) * 10.0
    _finite_positive("orbit radius", radius)
    if radius < turn_radius:
        raise MissionError(f"orbit radius {radius:.0f} m is tighter than the formation's "
                           f"turn radius {turn_radius:.0f} m")
    return radius


def racetrack(centre: tuple[float, float], course_deg: float, length: float,
              radius: float, turn_radius: float, clockwise: bool = True,
              arc_points: int = 4) -> list[tuple[float, float]]:
    """The waypoints (x, y) of a racetrack about ``centre``: two straights of ``length``
    on course ``course_deg`` and its reverse, ``2 * radius`` apart, joined by half circles
    drawn as ``arc_points`` waypoints each. The route is a loop (the first waypoint is not
    repeated). Raises :class:`MissionError` for a radius tighter than the formation's."""
    _finite_positive("straight length", length)
    r = orbit_radius(radius, turn_radius)
    if not math.isfinite(course_deg):
        raise MissionError(f"course must be finite, not {course_deg!r}")
    c = math.radians(course_deg)
    ux, uy = math.sin(c), math.cos(c)
    side = 1.0 if clockwise else -1.0
    nx, ny = side * uy, -side * ux  # towards the return straight (right, clockwise)
    cx, cy = centre
    half = 0.5 * length
    out: list[tuple[float, float]] = []
    for sgn in (1.0, -1.0):  # outbound straight and its turn, then the return
        out.append((cx - sgn * (half * ux + r * nx), cy - sgn * (half * uy + r * ny)))
        out.append((cx + sgn * (half * ux - r * nx), cy + sgn * (half * uy - r * ny)))
        tx, ty = cx + sgn * half * ux, cy + sgn * half * uy  # the turn's centre
        for k in range(1, arc_points + 1):
            a = math.pi * k / (arc_points + 1)
            out.append((tx + sgn * r * (-nx * math.cos(a) + ux * math.sin(a)),
                        ty + sgn * r * (-ny * math.cos(a) + uy * math.sin(a))))
    return out
