"""Import of QGroundControl ``.plan`` files (the thesis planned its missions in QGroundControl).

A ``.plan`` file is JSON: ``{"fileType": "Plan", "version": 1, "mission": {...},
"geoFence": {...}, "rallyPoints": {...}}``. Supported mission items (``"SimpleItem"``, MAVLink
command numbers):

* 16 ``NAV_WAYPOINT``: params[4..6] = lat, lon, alt; params[1] = acceptance radius (m, if > 0).
* 22 ``NAV_TAKEOFF``: a waypoint at its position (home when lat/lon are empty) and altitude.
  The autopilot flies the take-off itself; the supervisor only uses the point.
* 21 ``NAV_LAND``: the last waypoint, and ``end = "land"`` (hand over to the autopilot).
* 20 ``NAV_RETURN_TO_LAUNCH``: ``end = "return_home"``.
* 178 ``DO_CHANGE_SPEED``: params[1] = speed (m/s) for every following waypoint (-1 or 0:
  no change).
* Other ``DO_`` commands (176-252, except 177 ``DO_JUMP``) do not move the aircraft: skipped,
  with a line in ``Mission.notes``.

Altitude frames: 0/5 (``GLOBAL``: AMSL) as is, 3/6 (``GLOBAL_RELATIVE_ALT``) plus the planned
home altitude; terrain frames are rejected. Everything else (loiters, delays, ``DO_JUMP``,
conditions, ``"ComplexItem"`` surveys and corridor scans, items after a land or return) is
rejected with a message naming the item, since flying a plan other than the one drawn is
worse than not flying it.

Geofence: one inclusion polygon, or one inclusion circle (imported as a 72-gon inscribed in
it); exclusion zones are rejected. QGroundControl fences have no floor or ceiling. Rally
points (altitudes relative to home) become ``Mission.rally_points`` (AMSL).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from supervisor.geodesy import LocalFrame
from supervisor.navigation.plan import (
    ALT_RANGE_M,
    GeofenceSpec,
    Home,
    Mission,
    MissionFileError,
    Problems,
    Waypoint,
)
from supervisor.navigation.validation import validate_mission

NAV_WAYPOINT = 16
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_JUMP = 177
DO_CHANGE_SPEED = 178
_FRAMES_AMSL = (0, 5)
_FRAMES_RELATIVE = (3, 6)
_COMMAND_NAMES = {
    17: "NAV_LOITER_UNLIM", 18: "NAV_LOITER_TURNS", 19: "NAV_LOITER_TIME",
    31: "NAV_LOITER_TO_ALT", 84: "NAV_VTOL_TAKEOFF", 85: "NAV_VTOL_LAND", 93: "NAV_DELAY",
    112: "CONDITION_DELAY", 114: "CONDITION_DISTANCE", 115: "CONDITION_YAW",
    177: "DO_JUMP", 2000: "IMAGE_START_CAPTURE", 2001: "IMAGE_STOP_CAPTURE",
}
CIRCLE_VERTICES = 72


def _num(v: Any) -> float | None:
    if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    return None


def load_qgc_plan(path: str | Path) -> Mission:
    """Import a QGroundControl ``.plan`` file as a :class:`Mission`.

    Raises :class:`MissionFileError` listing every problem, each naming the item
    (``FILE: mission.items[4] (QGC item 5): command 19 (NAV_LOITER_TIME) is not supported``).
    """
    src = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionFileError([f"{src}: cannot read: {exc.strerror or exc}"]) from exc
    except UnicodeDecodeError as exc:
        raise MissionFileError([f"{src}: not UTF-8 text (byte {exc.start})"]) from exc
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError([f"{src}:{exc.lineno}:{exc.colno}: {exc.msg}"]) from exc
    return parse_qgc_plan(doc, src)


def parse_qgc_plan(doc: Any, source: str = "<plan>") -> Mission:
    """A :class:`Mission` from a parsed ``.plan`` document (see :func:`load_qgc_plan`)."""
    p = Problems(source)
    if not isinstance(doc, Mapping):
        p.add("", "not a QGroundControl plan (top level is not a JSON object)")
        p.raise_if_any()
    if doc.get("fileType") != "Plan":
        p.add("fileType", f"expected \"Plan\", found {doc.get('fileType')!r}")
    if doc.get("version") != 1:
        p.add("version", f"unsupported plan version {doc.get('version')!r} (expected 1)")
    mission = doc.get("mission")
    if not isinstance(mission, Mapping):
        p.add("mission", "missing")
        p.raise_if_any()

    home: Home | None = None
    hp = mission.get("plannedHomePosition")
    if not (isinstance(hp, list) and len(hp) == 3 and all(_num(v) is not None for v in hp)):
        p.add("mission.plannedHomePosition", f"must be [lat, lon, alt], not {hp!r}")
    else:
        lat, lon, alt = (float(v) for v in hp)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and
                ALT_RANGE_M[0] <= alt <= ALT_RANGE_M[1]):
            p.add("mission.plannedHomePosition", f"{hp!r} is out of range")
        else:
            home = Home(lat, lon, alt)
    cruise = mission.get("cruiseSpeed")
    default_speed = _num(cruise) if cruise is not None else None
    if cruise is not None and (default_speed is None or default_speed <= 0):
        p.add("mission.cruiseSpeed", f"must be a positive number, not {cruise!r}")
        default_speed = None

    items = mission.get("items")
    if not isinstance(items, list):
        p.add("mission.items", "missing or not a list")
        items = []
    waypoints: list[Waypoint] = []
    notes: list[str] = []
    end = "loiter"
    speed: float | None = None
    finished_by: str | None = None
    for i, item in enumerate(items):
        where = f"mission.items[{i}] (QGC item {i + 1})"
        if not isinstance(item, Mapping):
            p.add(where, "not a JSON object")
            continue
        kind = item.get("type")
        if kind == "ComplexItem":
            p.add(where, f"complex item {item.get('complexItemType', '?')!r} is not "
                         "supported; convert it to waypoints in QGroundControl")
            continue
        if kind != "SimpleItem":
            p.add(where, f"unknown item type {kind!r}")
            continue
        cmd = item.get("command")
        params = item.get("params")
        if not isinstance(cmd, int) or isinstance(cmd, bool):
            p.add(where, f"command must be an integer, not {cmd!r}")
            continue
        if not (isinstance(params, list) and len(params) == 7):
            p.add(where, "params must be a list of 7 values")
            continue
        name = _COMMAND_NAMES.get(cmd, "")
        label = f"command {cmd} ({name})" if name else f"command {cmd}"
        if cmd in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH) and finished_by:
            p.add(where, f"follows {finished_by}; nothing after it is flown")
            continue
        if cmd == DO_CHANGE_SPEED:
            v = _num(params[1])
            if v is None:
                p.add(where, f"DO_CHANGE_SPEED speed {params[1]!r} is not a number")
            elif v > 0:
                speed = v
            continue
        if cmd == NAV_RETURN_TO_LAUNCH:
            end, finished_by = "return_home", "RETURN_TO_LAUNCH"
            continue
        if cmd in (NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND):
            wp = _nav_point(item, params, cmd, home, speed, where, p)
            if wp is not None:
                waypoints.append(wp)
            if cmd == NAV_LAND:
                end, finished_by = "land", "LAND"
            continue
        if 176 <= cmd <= 252 and cmd != DO_JUMP:
            notes.append(f"{where}: skipped {label}: not a navigation command")
            continue
        p.add(where, f"{label} is not supported (supported: 16 waypoint, 22 takeoff, "
                     "21 land, 20 return to launch, 178 change speed)")

    fence = _fence(doc.get("geoFence"), p, notes)
    rally: list[tuple[float, float, float]] = []
    rp = doc.get("rallyPoints")
    points = rp.get("points", []) if isinstance(rp, Mapping) else []
    if not isinstance(points, list):
        p.add("rallyPoints.points", "must be a list")
        points = []
    if home is not None:
        for k, pt in enumerate(points):
            vals = [_num(v) for v in pt] if isinstance(pt, list) and len(pt) == 3 else []
            if len(vals) != 3 or any(v is None for v in vals):
                p.add(f"rallyPoints.points[{k}]", f"must be [lat, lon, alt], not {pt!r}")
                continue
            lat, lon, alt = (float(v) for v in vals if v is not None)
            rally.append((lat, lon, home.alt_m + alt))
    if not waypoints and not p.items:
        p.add("mission.items", "no waypoint (needs at least one waypoint, takeoff or land)")
    p.raise_if_any()
    assert home is not None
    result = Mission(
        home=home, waypoints=tuple(waypoints), default_speed=default_speed, end=end,
        geofence=fence, name=Path(source).stem, source=source, rally_points=tuple(rally),
        notes=tuple(notes),
    )
    validate_mission(result)
    return result


def _nav_point(item: Mapping[str, Any], params: list[Any], cmd: int, home: Home | None,
               speed: float | None, where: str, p: Problems) -> Waypoint | None:
    frame = item.get("frame")
    lat, lon, alt = _num(params[4]), _num(params[5]), _num(params[6])
    if cmd == NAV_TAKEOFF and home is not None and (lat is None or lon is None
                                                    or (lat == 0.0 and lon == 0.0)):
        lat, lon = home.lat_deg, home.lon_deg
    if lat is None or lon is None or alt is None:
        p.add(where, f"params[4..6] must be lat, lon, alt numbers, not {params[4:7]!r}")
        return None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        p.add(where, f"position {lat}, {lon} is out of range")
        return None
    if frame in _FRAMES_RELATIVE:
        if home is None:
            return None
        alt += home.alt_m
    elif frame not in _FRAMES_AMSL:
        p.add(where, f"altitude frame {frame!r} is not supported (0/5 AMSL, 3/6 relative "
                     "to home; terrain-following needs a terrain model)")
        return None
    acc = _num(params[1]) if cmd == NAV_WAYPOINT else None
    return Waypoint(lat, lon, alt, speed, acc if acc and acc > 0 else None)


def _fence(gf: Any, p: Problems, notes: list[str]) -> GeofenceSpec | None:
    if gf is None:
        return None
    if not isinstance(gf, Mapping):
        p.add("geoFence", "must be an object")
        return None
    found: list[tuple[str, tuple[tuple[float, float], ...]]] = []
    polygons, circles = gf.get("polygons", []), gf.get("circles", [])
    if not isinstance(polygons, list):
        p.add("geoFence.polygons", "must be a list")
        polygons = []
    if not isinstance(circles, list):
        p.add("geoFence.circles", "must be a list")
        circles = []
    for k, poly in enumerate(polygons):
        where = f"geoFence.polygons[{k}]"
        if not isinstance(poly, Mapping) or not isinstance(poly.get("polygon"), list):
            p.add(where, "must be an object with a polygon list")
            continue
        if poly.get("inclusion", True) is not True:
            p.add(where, "exclusion zones are not supported (only one inclusion fence)")
            continue
        pts: list[tuple[float, float]] = []
        for j, pt in enumerate(poly["polygon"]):
            lat = _num(pt[0]) if isinstance(pt, list) and len(pt) == 2 else None
            lon = _num(pt[1]) if isinstance(pt, list) and len(pt) == 2 else None
            if lat is None or lon is None or not (-90 <= lat <= 90 and -180 <= lon <= 180):
                p.add(f"{where}.polygon[{j}]", f"must be [lat, lon], not {pt!r}")
                continue
            pts.append((lat, lon))
        found.append((where, tuple(pts)))
    for k, circ in enumerate(circles):
        where = f"geoFence.circles[{k}]"
        c = circ.get("circle") if isinstance(circ, Mapping) else None
        center = c.get("center") if isinstance(c, Mapping) else None
        radius = _num(c.get("radius")) if isinstance(c, Mapping) else None
        if not (isinstance(center, list) and len(center) == 2
                and all(_num(v) is not None for v in center) and radius and radius > 0):
            p.add(where, "must be {circle: {center: [lat, lon], radius: m}}")
            continue
        if isinstance(circ, Mapping) and circ.get("inclusion", True) is not True:
            p.add(where, "exclusion zones are not supported (only one inclusion fence)")
            continue
        fr = LocalFrame(float(center[0]), float(center[1]), 0.0)
        ring = []
        for j in range(CIRCLE_VERTICES):
            a = 2.0 * math.pi * j / CIRCLE_VERTICES
            rlat, rlon, _ = fr.to_lla(radius * math.sin(a), radius * math.cos(a), 0.0)
            ring.append((float(rlat), float(rlon)))
        notes.append(f"{where}: circle of radius {radius:g} m imported as a "
                     f"{CIRCLE_VERTICES}-gon inscribed in it")
        found.append((where, tuple(ring)))
    if len(found) > 1:
        p.add("geoFence", f"{len(found)} inclusion fences; only one is supported")
        return None
    if not found:
        return None
    return GeofenceSpec(found[0][1])
