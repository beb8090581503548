"""The bounding-box prefilters of ``point_in_polygon`` and ``Geofence.segment_leaves`` (added
for route uploads, issue 12) give the answers of testing every edge."""

from __future__ import annotations

import itertools
import math
import random

from supervisor.navigation import geofence as gf
from supervisor.navigation.geofence import Geofence, Point


def reference_point_in_polygon(x: float, y: float, pts: list[Point]) -> bool:
    inside = False
    for i in range(len(pts)):
        a, b = pts[i - 1], pts[i]
        if gf.point_segment_distance(x, y, a, b) <= gf.BOUNDARY_EPS_M:
            return True
        (xa, ya), (xb, yb) = a, b
        if (ya > y) != (yb > y):
            xi = xa + (y - ya) * (xb - xa) / (yb - ya)
            if xi > x:
                inside = not inside
    return inside


def reference_cuts(fence: Geofence, a: Point, b: Point) -> list[float]:
    ts = {0.0, 1.0}
    poly = fence.polygon
    for i in range(len(poly)):
        ts.update(gf._segment_params(a, b, poly[i - 1], poly[i]))
    return sorted(ts)


def reference_segment_leaves(fence: Geofence, a: Point, b: Point) -> bool:
    poly = fence.polygon
    cuts = reference_cuts(fence, a, b)
    pts = cuts + [0.5 * (t0 + t1) for t0, t1 in itertools.pairwise(cuts) if t1 - t0 >= 1e-12]
    return any(not reference_point_in_polygon(a[0] + t * (b[0] - a[0]),
                                              a[1] + t * (b[1] - a[1]), list(poly))
               for t in pts)


POLYGONS: list[list[Point]] = [
    [(1000 * math.cos(2 * math.pi * k / 72), 1000 * math.sin(2 * math.pi * k / 72))
     for k in range(72)],
    [(0, 0), (400, 0), (400, 400), (200, 100), (0, 400)],  # concave
    [(0, 0), (300, 0), (300, 300), (0, 300)],
]


def test_the_prefilters_agree_with_testing_every_edge() -> None:
    rng = random.Random(12)
    for poly in POLYGONS:
        fence = Geofence(tuple(poly))
        probes: list[Point] = list(poly)
        probes += [((a[0] + b[0]) / 2, (a[1] + b[1]) / 2) for a, b in zip(poly, poly[1:] + poly[:1],
                                                                          strict=True)]
        probes += [(rng.uniform(-1200, 1200), rng.uniform(-1200, 1200)) for _ in range(200)]
        for x, y in probes:
            assert gf.point_in_polygon(x, y, poly) == reference_point_in_polygon(x, y, poly)
        for _ in range(120):
            a, b = rng.sample(probes, 2)
            assert fence.cuts(a, b) == reference_cuts(fence, a, b), (a, b)
            assert fence.segment_leaves(a, b) == reference_segment_leaves(fence, a, b), (a, b)
