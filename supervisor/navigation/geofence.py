"""The geofence: a horizontal polygon with an optional floor and ceiling.

Used three ways: by the mission checker (does the route stay inside?), by the supervisor each
cycle (is the aircraft outside, or about to leave?), and by failsafes (where is "inside"?).
The polygon lives in the local ENU frame (metres); floor and ceiling are altitudes in metres
AMSL, compared with the aircraft's altitude recovered from local ``z`` (local "up" drops
below the altitude by the Earth's curvature, ``d^2 / 2R``: 0.8 m at 3.2 km, corrected here).

Polygon tests are robust: a point on an edge or vertex counts as inside (so a route drawn
along the fence is not a breach), concave polygons are handled by an even-odd crossing test
with half-open edges, and the polygon itself is validated (at least 3 distinct vertices,
non-zero area, no self-intersection, no spikes) because a bowtie fence has no meaningful
inside.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from supervisor.errors import MissionError
from supervisor.geodesy import LocalFrame
from supervisor.model import LocalState
from supervisor.navigation.plan import Mission

EARTH_RADIUS_M = 6_371_000.0
#: Points closer than this to an edge (m) are "on the boundary", hence inside.
BOUNDARY_EPS_M = 1e-6
Point = tuple[float, float]
#: How far ahead (s) :meth:`Geofence.breach` predicts a breach (the supervisor's default);
#: a generated fence leaves this much flight beyond every waypoint.
BREACH_LOOKAHEAD_S = 10.0


def _cross(ox: float, oy: float, ax: float, ay: float, bx: float, by: float) -> float:
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


def _on_segment(px: float, py: float, a: Point, b: Point, eps: float = BOUNDARY_EPS_M) -> bool:
    return point_segment_distance(px, py, a, b) <= eps


def point_segment_distance(px: float, py: float, a: Point, b: Point) -> float:
    """Distance (m) from point ``(px, py)`` to segment ``a``-``b``."""
    ax, ay = a
    bx, by = b
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    if l2 == 0.0:
        return math.hypot(px - ax, py - ay)
    t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / l2))
    return math.hypot(px - (ax + t * dx), py - (ay + t * dy))


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """True if closed segments ``a-b`` and ``c-d`` share at least one point."""
    d1 = _cross(c[0], c[1], d[0], d[1], a[0], a[1])
    d2 = _cross(c[0], c[1], d[0], d[1], b[0], b[1])
    d3 = _cross(a[0], a[1], b[0], b[1], c[0], c[1])
    d4 = _cross(a[0], a[1], b[0], b[1], d[0], d[1])
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return (
        _on_segment(a[0], a[1], c, d)
        or _on_segment(b[0], b[1], c, d)
        or _on_segment(c[0], c[1], a, b)
        or _on_segment(d[0], d[1], a, b)
    )


def _segment_params(a: Point, b: Point, c: Point, d: Point) -> list[float]:
    """Parameters ``t`` in [0, 1] along ``a-b`` where it meets segment ``c-d``."""
    rx, ry = b[0] - a[0], b[1] - a[1]
    sx, sy = d[0] - c[0], d[1] - c[1]
    denom = rx * sy - ry * sx
    qx, qy = c[0] - a[0], c[1] - a[1]
    out: list[float] = []
    if denom != 0.0:
        t = (qx * sy - qy * sx) / denom
        u = (qx * ry - qy * rx) / denom
        if -1e-12 <= t <= 1 + 1e-12 and -1e-12 <= u <= 1 + 1e-12:
            out.append(min(1.0, max(0.0, t)))
        return out
    # Parallel: collinear overlap contributes its end points.
    l2 = rx * rx + ry * ry
    if l2 == 0.0 or abs(qx * ry - qy * rx) > 1e-9 * math.sqrt(l2):
        return out
    for px, py in (c, d):
        t = ((px - a[0]) * rx + (py - a[1]) * ry) / l2
        if 0.0 <= t <= 1.0:
            out.append(t)
    return out


def polygon_problems(points: Sequence[Point]) -> list[str]:
    """Why ``points`` is not a usable fence polygon (empty list if it is).

    A closing vertex equal to the first is allowed and ignored.
    """
    pts = _open_ring(points)
    problems: list[str] = []
    for i, (x, y) in enumerate(pts):
        if not (math.isfinite(x) and math.isfinite(y)):
            return [f"vertex {i} is not finite"]
    if len(pts) < 3:
        return [f"needs at least 3 vertices, has {len(pts)}"]
    n = len(pts)
    for i in range(n):
        a, b = pts[i], pts[(i + 1) % n]
        if math.hypot(b[0] - a[0], b[1] - a[1]) < 0.01:
            problems.append(f"vertices {i} and {(i + 1) % n} are the same point")
    if problems:
        return problems
    for i in range(n):
        a, b, c = pts[i - 1], pts[i], pts[(i + 1) % n]
        cr = _cross(a[0], a[1], b[0], b[1], c[0], c[1])
        dot = (b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])
        lab = math.hypot(b[0] - a[0], b[1] - a[1]) * math.hypot(c[0] - b[0], c[1] - b[1])
        if abs(cr) <= 1e-9 * lab and dot < 0:
            problems.append(f"folds back on itself at vertex {i}")
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if segments_intersect(pts[i], pts[(i + 1) % n], pts[j], pts[(j + 1) % n]):
                problems.append(f"is self-intersecting (edges {i} and {j} cross)")
    if not problems and abs(_signed_area(pts)) < 1.0:
        problems.append("has no area (all vertices on a line)")
    return problems


def _open_ring(points: Sequence[Point]) -> list[Point]:
    pts = [(float(x), float(y)) for x, y in points]
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts.pop()
    return pts


def _signed_area(pts: Sequence[Point]) -> float:
    s = 0.0
    for i in range(len(pts)):
        x1, y1 = pts[i - 1]
        x2, y2 = pts[i]
        s += x1 * y2 - x2 * y1
    return s / 2.0


def point_in_polygon(x: float, y: float, pts: Sequence[Point]) -> bool:
    """Even-odd test; points on the boundary (within 1 micrometre) count as inside.

    The distance to an edge is computed only for the edges whose bounding box, grown by the
    boundary tolerance, holds the point (the others are farther than it): the same answer
    as testing every edge, several times faster (a route check makes thousands of calls).
    """
    if not pts:
        return False
    eps = BOUNDARY_EPS_M
    lo_x, hi_x, lo_y, hi_y = x - eps, x + eps, y - eps, y + eps
    inside = False
    xa, ya = pts[-1]
    for xb, yb in pts:
        if ((xa <= hi_x or xb <= hi_x) and (xa >= lo_x or xb >= lo_x)
                and (ya <= hi_y or yb <= hi_y) and (ya >= lo_y or yb >= lo_y)
                and point_segment_distance(x, y, (xa, ya), (xb, yb)) <= eps):
            return True
        if (ya > y) != (yb > y):  # half-open: each vertex counted once
            xi = xa + (y - ya) * (xb - xa) / (yb - ya)
            if xi > x:
                inside = not inside
        xa, ya = xb, yb
    return inside


@dataclass(frozen=True, slots=True)
class Geofence:
    """An inclusion polygon (local ENU metres) with optional floor and ceiling (m AMSL).

    ``alt0_m`` is the altitude of the local frame's origin, so local ``z`` can be turned back
    into altitude. ``z_amsl``: the points checked carry the altitude itself (m AMSL) as
    their ``z``, as the supervisor's states do (``supervisor.state``), not local up; their
    altitude is then ``z`` as it is. Raises :class:`MissionError` for an invalid polygon or
    floor above ceiling.
    """

    polygon: tuple[Point, ...]
    floor_m: float | None = None
    ceiling_m: float | None = None
    alt0_m: float = 0.0
    z_amsl: bool = False

    def __post_init__(self) -> None:
        pts = tuple(_open_ring(self.polygon))
        object.__setattr__(self, "polygon", pts)
        problems = [f"geofence polygon {p}" for p in polygon_problems(pts)]
        for name, value in (("floor", self.floor_m), ("ceiling", self.ceiling_m)):
            if value is not None and not math.isfinite(value):
                problems.append(f"geofence {name} {value!r} is not finite")
        if (self.floor_m is not None and self.ceiling_m is not None
                and self.floor_m >= self.ceiling_m):
            problems.append(f"geofence floor {self.floor_m} m is not below ceiling "
                            f"{self.ceiling_m} m")
        if problems:
            raise MissionError("; ".join(problems))

    @classmethod
    def from_latlon(cls, points: Sequence[tuple[float, float]], frame: LocalFrame,
                    floor_m: float | None = None, ceiling_m: float | None = None, *,
                    z_amsl: bool = False) -> Geofence:
        """A fence from ``[(lat_deg, lon_deg), ...]`` expressed in ``frame``."""
        xy: list[Point] = []
        for lat, lon in points:
            e, n, _ = frame.to_enu(lat, lon, frame.alt0_m)
            xy.append((float(e), float(n)))
        return cls(tuple(xy), floor_m, ceiling_m, frame.alt0_m, z_amsl)

    @classmethod
    def from_mission(cls, mission: Mission, frame: LocalFrame | None = None, *,
                     z_amsl: bool = False) -> Geofence | None:
        """The mission's fence in ``frame`` (default: the mission's home frame), or None;
        ``z_amsl`` as the class says."""
        if mission.geofence is None:
            return None
        fr = frame or mission.frame()
        spec = mission.geofence
        return cls.from_latlon(spec.polygon, fr, spec.floor_m, spec.ceiling_m, z_amsl=z_amsl)

    # -- queries -----------------------------------------------------------------------
    def altitude(self, x: float, y: float, z: float) -> float:
        """Altitude (m AMSL) of local point ``(x, y, z)``, corrected for Earth curvature
        (``z`` itself with ``z_amsl``)."""
        if self.z_amsl:
            return z
        return self.alt0_m + z + (x * x + y * y) / (2.0 * EARTH_RADIUS_M)

    def contains_xy(self, x: float, y: float) -> bool:
        """True if ``(x, y)`` is inside the polygon or on its boundary."""
        return point_in_polygon(x, y, self.polygon)

    def violation(self, x: float, y: float, z: float) -> str | None:
        """Why local point ``(x, y, z)`` is outside the fence, or None if inside."""
        if not self.contains_xy(x, y):
            return "outside polygon"
        return self.altitude_violation(self.altitude(x, y, z))

    def altitude_violation(self, alt_m: float) -> str | None:
        """``"below floor"``/``"above ceiling"`` for altitude ``alt_m`` (m AMSL), or None."""
        if self.floor_m is not None and alt_m < self.floor_m:
            return "below floor"
        if self.ceiling_m is not None and alt_m > self.ceiling_m:
            return "above ceiling"
        return None

    def contains(self, x: float, y: float, z: float) -> bool:
        """True if local point ``(x, y, z)`` is inside the fence (boundary included)."""
        return self.violation(x, y, z) is None

    def distance_to_boundary(self, x: float, y: float) -> float:
        """Horizontal distance (m) to the nearest polygon edge, positive inside, negative out."""
        n = len(self.polygon)
        d = min(point_segment_distance(x, y, self.polygon[i - 1], self.polygon[i])
                for i in range(n))
        return d if self.contains_xy(x, y) else -d

    def breach(self, own: LocalState, lookahead_s: float = BREACH_LOOKAHEAD_S,
               step_s: float = 0.5
               ) -> str | None:
        """Is the aircraft outside, or will it leave within ``lookahead_s``?

        Returns ``"outside polygon"``, ``"below floor"``, ``"above ceiling"``, or
        ``"will leave in N s (<reason>)"`` from a constant-turn-rate prediction
        (:meth:`LocalState.predict`) sampled every ``step_s``; None when clear.
        """
        now = self.violation(own.x, own.y, own.z)
        if now is not None:
            return now
        if lookahead_s <= 0.0 or step_s <= 0.0:
            return None
        steps = max(1, math.ceil(lookahead_s / step_s))
        for k in range(1, steps + 1):
            dt = min(k * step_s, lookahead_s)
            p = own.predict(own.t + dt)
            why = self.violation(p.x, p.y, p.z)
            if why is not None:
                return f"will leave in {dt:.1f} s ({why})"
        return None

    def segment_leaves(self, a: Point, b: Point) -> bool:
        """True if any part of segment ``a-b`` lies outside the polygon.

        Splits the segment where it meets the boundary and tests the middle of each piece,
        so concave corners and legs grazing a vertex are judged correctly.
        """
        cuts = self.cuts(a, b)
        for t in cuts:
            px, py = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
            if not self.contains_xy(px, py):
                return True
        for t0, t1 in itertools.pairwise(cuts):
            if t1 - t0 < 1e-12:
                continue
            tm = 0.5 * (t0 + t1)
            px, py = a[0] + tm * (b[0] - a[0]), a[1] + tm * (b[1] - a[1])
            if not self.contains_xy(px, py):
                return True
        return False

    def cuts(self, a: Point, b: Point) -> list[float]:
        """Where segment ``a-b`` meets the boundary: parameters in [0, 1], sorted, with both
        ends."""
        ts = {0.0, 1.0}
        n = len(self.polygon)
        # Only an edge whose bounding box comes within a millimetre of the leg's can meet it
        # (the tolerances of ``_segment_params`` are far below that for legs of 100 km):
        # the same cuts as trying every edge, without the cost for a long route.
        m = 1e-3
        lo_x, hi_x = min(a[0], b[0]) - m, max(a[0], b[0]) + m
        lo_y, hi_y = min(a[1], b[1]) - m, max(a[1], b[1]) + m
        for i in range(n):
            c, d = self.polygon[i - 1], self.polygon[i]
            if ((c[0] < lo_x and d[0] < lo_x) or (c[0] > hi_x and d[0] > hi_x)
                    or (c[1] < lo_y and d[1] < lo_y) or (c[1] > hi_y and d[1] > hi_y)):
                continue
            ts.update(_segment_params(a, b, c, d))
        return sorted(ts)

    def check_route(self, mission: Mission, frame: LocalFrame | None = None) -> list[str]:
        """Problems with ``mission`` against this fence, one message per waypoint or leg.

        Reports waypoints outside (or below the floor / above the ceiling), legs that cross
        the boundary (``leg waypoints[1] -> waypoints[2] crosses the geofence boundary``),
        including the closing leg of a looped route and the leg home for ``end =
        "return_home"``, and an end-of-route loiter circle that leaves the fence.
        """
        fr = frame or mission.frame()
        pts: list[tuple[float, float, float]] = []
        for wp in mission.waypoints:
            e, n, _ = fr.to_enu(wp.lat_deg, wp.lon_deg, fr.alt0_m)
            pts.append((float(e), float(n), wp.alt_m))
        problems: list[str] = []
        for i, (x, y, alt) in enumerate(pts):
            if not self.contains_xy(x, y):
                problems.append(f"waypoints[{i}] is outside the geofence polygon")
            why = self.altitude_violation(alt)
            if why is not None:
                problems.append(f"waypoints[{i}] altitude {alt:.1f} m is {why}")
        legs: list[tuple[str, str, Point, Point]] = []
        for i in range(1, len(pts)):
            legs.append((f"waypoints[{i - 1}]", f"waypoints[{i}]", pts[i - 1][:2], pts[i][:2]))
        if mission.loop and len(pts) > 1:
            legs.append((f"waypoints[{len(pts) - 1}]", "waypoints[0]", pts[-1][:2], pts[0][:2]))
        elif mission.end == "return_home":
            he, hn, _ = fr.to_enu(mission.home.lat_deg, mission.home.lon_deg, fr.alt0_m)
            legs.append((f"waypoints[{len(pts) - 1}]", "home", pts[-1][:2],
                         (float(he), float(hn))))
        for name_a, name_b, a, b in legs:
            if self.segment_leaves(a, b):
                problems.append(f"leg {name_a} -> {name_b} crosses the geofence boundary")
        if not mission.loop and mission.end == "loiter":
            cx, cy = pts[-1][:2]
            r = mission.loiter.radius_m
            for k in range(72):
                ang = 2.0 * math.pi * k / 72
                if not self.contains_xy(cx + r * math.sin(ang), cy + r * math.cos(ang)):
                    problems.append(f"loiter circle at waypoints[{len(pts) - 1}] "
                                    f"(radius {r:.0f} m) leaves the geofence")
                    break
        return problems
