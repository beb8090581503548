"""Area files: the polygon a survey covers (and optionally home and a fence), in TOML.

```toml
name = "north field"              # optional
ground_alt = 92.0                 # m AMSL of the ground under the area (for heights AGL)
polygon = [[44.430, 26.100], [44.430, 26.114], [44.439, 26.114], [44.439, 26.100]]
[home]                            # optional; default: the first vertex at ground_alt
lat = 44.4295
lon = 26.0995
alt = 92.0
[geofence]                        # optional; same format as a mission's [geofence]
polygon = [[...], ...]
floor = 100.0
ceiling = 400.0
```

Loading is strict, as for missions: unknown keys, bad numbers, fewer than 3 vertices, a
self-intersecting or empty polygon are one line each, ``FILE: where: why``.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from shapely.geometry import Polygon

from supervisor.errors import MissionError
from supervisor.geodesy import LocalFrame
from supervisor.navigation.mission import _latlon, _number, _parse_fence, _unknown_keys
from supervisor.navigation.plan import ALT_RANGE_M, GeofenceSpec, Home, MissionFileError, Problems
from supervisor.navigation.survey import check_area


@dataclass(frozen=True)
class Area:
    """A survey area: its vertices ``(lat, lon)``, home, the ground altitude and a fence."""

    polygon: tuple[tuple[float, float], ...]
    home: Home
    ground_alt_m: float
    geofence: GeofenceSpec | None = None
    name: str = ""
    source: str = ""

    def frame(self) -> LocalFrame:
        """The local ENU frame at home (the mission's frame)."""
        return LocalFrame(self.home.lat_deg, self.home.lon_deg, self.home.alt_m)

    def local_polygon(self, frame: LocalFrame | None = None) -> Polygon:
        """The area in local metres (x east, y north)."""
        fr = frame or self.frame()
        pts = []
        for lat, lon in self.polygon:
            e, n, _ = fr.to_enu(lat, lon, self.ground_alt_m)
            pts.append((float(e), float(n)))
        return Polygon(pts)


def parse_area(data: dict[str, Any], source: str = "<area>") -> Area:
    """An :class:`Area` from parsed TOML; raises :class:`MissionFileError`."""
    p = Problems(source)
    _unknown_keys(data, ("name", "ground_alt", "polygon", "home", "geofence"), "", p)
    name = data.get("name", "")
    if not isinstance(name, str):
        p.add("name", "must be a string")
        name = ""
    ground = _number(data, "ground_alt", "", p, lo=ALT_RANGE_M[0], hi=ALT_RANGE_M[1])
    pts: list[tuple[float, float]] = []
    poly = data.get("polygon")
    if not isinstance(poly, list):
        p.add("polygon", "missing (an array of [lat, lon] pairs)" if poly is None
              else "must be an array of [lat, lon] pairs")
    else:
        for i, pt in enumerate(poly):
            if not (isinstance(pt, list) and len(pt) == 2):
                p.add(f"polygon[{i}]", f"must be a [lat, lon] pair, not {pt!r}")
                continue
            lat, lon = _latlon({"lat": pt[0], "lon": pt[1]}, f"polygon[{i}]", p)
            if lat is not None and lon is not None:
                pts.append((lat, lon))
        if len(pts) == len(poly) and len(pts) < 3:
            p.add("polygon", f"is empty: {len(pts)} vertices (needs at least 3)")
    home: Home | None = None
    h = data.get("home")
    if h is not None:
        if not isinstance(h, dict):
            p.add("home", "must be a table with lat, lon, alt")
        else:
            _unknown_keys(h, ("lat", "lon", "alt"), "home", p)
            lat, lon = _latlon(h, "home", p)
            alt = _number(h, "alt", "home", p, lo=ALT_RANGE_M[0], hi=ALT_RANGE_M[1])
            if lat is not None and lon is not None and alt is not None:
                home = Home(lat, lon, alt)
    fence = _parse_fence(data["geofence"], p) if "geofence" in data else None
    p.raise_if_any()
    assert ground is not None
    if home is None:
        home = Home(pts[0][0], pts[0][1], ground)
    area = Area(tuple(pts), home, ground, fence, name, source)
    try:
        check_area(area.local_polygon())
    except MissionError as exc:
        raise MissionFileError([f"{source}: polygon: {exc}"]) from exc
    return area


def load_area(path: str | Path) -> Area:
    """Load an area file (format above); raises :class:`MissionFileError` naming it."""
    src = str(path)
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise MissionFileError([f"{src}: cannot read: {exc.strerror or exc}"]) from exc
    except UnicodeDecodeError as exc:
        raise MissionFileError([f"{src}: not UTF-8 text (byte {exc.start})"]) from exc
    except tomllib.TOMLDecodeError as exc:
        raise MissionFileError([f"{src}: {exc}"]) from exc
    return parse_area(data, src)
