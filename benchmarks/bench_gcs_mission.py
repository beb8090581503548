"""What a route upload costs the tick that takes its last item: the whole-route check.

The route is checked (the ``.plan`` loader's checks and the geofence) in the tick that
receives the last MISSION_ITEM_INT, so its time is that tick's extra time. Measured here
for routes of 10, 50 and ``MAX_ITEMS`` waypoints on a circle of 10 km radius inside a
72-vertex fence (a QGroundControl circle fence, imported as a 72-gon: the worst shape the
loaders make) and inside a 4-vertex one; "first" is the first upload to a mission (the
fence is built and its polygon checked, O(n^2)), "again" the next ones (the fence is kept).

Usage: ``python benchmarks/bench_gcs_mission.py``
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mav

from supervisor.gcs import mission_items as mi
from supervisor.geodesy import LocalFrame
from supervisor.navigation.plan import GeofenceSpec, Home, Mission, Waypoint

HOME = (45.27, 27.96, 300.0)


def fence(frame: LocalFrame, vertices: int) -> GeofenceSpec:
    ring = []
    for j in range(vertices):
        a = 2 * math.pi * (j + 0.5) / vertices
        lat, lon, _ = frame.to_lla(20_000 * math.sin(a), 20_000 * math.cos(a), 0.0)
        ring.append((float(lat), float(lon)))
    return GeofenceSpec(tuple(ring))


def route(frame: LocalFrame, n: int) -> list[mi.Item]:
    out = []
    for i in range(n):
        a = 2 * math.pi * i / n
        lat, lon, _ = frame.to_lla(10_000 * math.sin(a), 10_000 * math.cos(a), 0.0)
        out.append(mi.Item(i, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, (0, 0, 0, math.nan),
                           float(lat), float(lon), 100.0))
    return out


def main() -> None:
    frame = LocalFrame(*HOME)
    print(f"{'fence':>8} {'items':>6} {'first ms':>9} {'again ms':>9}")
    for vertices in (72, 4):
        for n in (10, 50, mi.MAX_ITEMS):
            spec = fence(frame, vertices)
            # a new spec each row: "first" pays for building the fence
            spec = GeofenceSpec(spec.polygon, None, 12_000.0 - n)
            mission = Mission(home=Home(*HOME),
                              waypoints=(Waypoint(HOME[0] + 0.001, HOME[1], 400.0),),
                              geofence=spec)
            items = route(frame, n)
            t0 = time.perf_counter()
            mi.route_from_items(items, mission, mission.home)
            first = time.perf_counter() - t0
            again = math.inf
            for _ in range(3):
                t0 = time.perf_counter()
                mi.route_from_items(items, mission, mission.home)
                again = min(again, time.perf_counter() - t0)
            print(f"{vertices:>8} {n:>6} {first * 1e3:>9.1f} {again * 1e3:>9.1f}")


if __name__ == "__main__":
    main()
