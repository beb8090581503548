"""A mission drawn as a PNG: the route, home, the fence, the area and the footprints.

For ``supervisor mission show --png`` and the pattern actions' ``--png``; matplotlib (the
``hil`` extra) is imported only here, when a picture is asked for.
"""

from __future__ import annotations

import io
import itertools

from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from supervisor.errors import MissionError
from supervisor.navigation.geofence import Geofence
from supervisor.navigation.plan import Mission
from supervisor.navigation.survey import swath_strips


def _rings(g: BaseGeometry) -> list[list[tuple[float, float]]]:
    polys = [g] if isinstance(g, Polygon) else list(getattr(g, "geoms", []))
    out = []
    for p in polys:
        if isinstance(p, Polygon) and not p.is_empty:
            out.append(list(p.exterior.coords))
            out.extend(list(r.coords) for r in p.interiors)
    return out


def leg_footprints(mission: Mission, swath: float) -> BaseGeometry:
    """The ground a sensor ``swath`` metres wide sees along every leg of ``mission``."""
    pts = [(p[0], p[1]) for p in mission.local_points()]
    return swath_strips([[a, b] for a, b in itertools.pairwise(pts)], swath)


def render(mission: Mission, *, area: Polygon | None = None,
           footprints: BaseGeometry | None = None) -> bytes:
    """PNG bytes of ``mission`` in its local frame (metres), with ``area`` and the
    ``footprints`` (local geometries) when given."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise MissionError("--png needs matplotlib (pip install '.[hil]')") from exc
    pts = [(p[0], p[1]) for p in mission.local_points()]
    fig, ax = plt.subplots(figsize=(8, 8))
    if footprints is not None:
        for ring in _rings(footprints):
            xs, ys = zip(*ring, strict=True)
            ax.fill(xs, ys, color="tab:green", alpha=0.25, lw=0)
    if area is not None:
        xs, ys = zip(*area.exterior.coords, strict=True)
        ax.plot(xs, ys, color="tab:green", lw=2, label="area")
    fence = Geofence.from_mission(mission)
    if fence is not None:
        ring = [*fence.polygon, fence.polygon[0]]
        ax.plot([p[0] for p in ring], [p[1] for p in ring], color="tab:red", ls="--",
                lw=1.5, label="geofence")
    hx, hy = mission.home_xy()
    route = [(hx, hy), *pts] + ([pts[0]] if mission.loop else [])
    ax.plot([p[0] for p in route], [p[1] for p in route], color="tab:blue", lw=1,
            marker=".", label="route")
    ax.plot([hx], [hy], marker="^", color="k", ls="", label="home")
    if mission.end == "loiter" and pts:
        import matplotlib.patches as mpatches
        ax.add_patch(mpatches.Circle(pts[-1], mission.loiter.radius_m, fill=False,
                                     color="tab:blue", ls=":"))
    ax.set_aspect("equal")
    ax.set_xlabel("east, m")
    ax.set_ylabel("north, m")
    ax.set_title(mission.name or mission.source)
    ax.legend(loc="best")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()
