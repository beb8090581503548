"""Missions: the route a leader (real or virtual) flies, and the loaders for mission files.

A mission is home, an ordered list of waypoints (latitude, longitude, altitude AMSL, optional
speed and acceptance radius), what to do at the end (loiter at the last waypoint, return
home, or hand over for landing, or loop back to the first), loiter defaults and an optional
geofence. The file format is TOML, documented in ``docs/mission-format.md``; QGroundControl
``.plan`` files are imported by :mod:`supervisor.navigation.qgc`. The types live in
:mod:`supervisor.navigation.plan` (re-exported here), the checks every loader shares in
:mod:`supervisor.navigation.validation`.

Loading is strict and collects every problem before failing, so a user fixes a file in one
pass: each problem reads ``FILE: waypoints[3].lat: why`` and the raised
:class:`MissionFileError` lists them in ``.problems``. TOML syntax errors read
``FILE:LINE:COL: message``.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from supervisor.errors import os_error_text
from supervisor.navigation.plan import (
    ALT_RANGE_M,
    DEFAULT_ACCEPTANCE_RADIUS_M,
    DEFAULT_LOITER_RADIUS_M,
    DUPLICATE_DISTANCE_M,
    END_ACTIONS,
    MAX_RANGE_M,
    GeofenceSpec,
    Home,
    LoiterSpec,
    Mission,
    MissionFileError,
    Problems,
    Waypoint,
)
from supervisor.navigation.qgc import load_qgc_plan
from supervisor.navigation.validation import validate_mission

FORMAT_VERSION = 1

__all__ = [
    "ALT_RANGE_M", "DEFAULT_ACCEPTANCE_RADIUS_M", "DEFAULT_LOITER_RADIUS_M",
    "DUPLICATE_DISTANCE_M", "END_ACTIONS", "FORMAT_VERSION", "MAX_RANGE_M", "GeofenceSpec",
    "Home", "LoiterSpec", "Mission", "MissionFileError", "Waypoint", "load_mission",
    "load_toml_mission", "parse_mission", "validate_mission",
]


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _number(table: Mapping[str, Any], key: str, where: str, p: Problems, *,
            required: bool = True, lo: float | None = None, hi: float | None = None,
            positive: bool = False) -> float | None:
    path = f"{where}.{key}" if where else key
    if key not in table:
        if required:
            p.add(path, "missing")
        return None
    v = table[key]
    if not _is_number(v):
        p.add(path, f"must be a number, not {type(v).__name__} {v!r}")
        return None
    x = float(v)
    if not math.isfinite(x):
        p.add(path, f"must be finite, not {x!r}")
        return None
    if positive and x <= 0.0:
        p.add(path, f"must be > 0, not {x:g}")
        return None
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        p.add(path, f"{x:g} is out of range [{lo:g}, {hi:g}]")
        return None
    return x


def _unknown_keys(table: Mapping[str, Any], allowed: Sequence[str], where: str,
                  p: Problems) -> None:
    for k in table:
        if k not in allowed:
            path = f"{where}.{k}" if where else k
            p.add(path, f"unknown key (allowed: {', '.join(allowed)})")


def _latlon(table: Mapping[str, Any], where: str, p: Problems
            ) -> tuple[float | None, float | None]:
    return (_number(table, "lat", where, p, lo=-90.0, hi=90.0),
            _number(table, "lon", where, p, lo=-180.0, hi=180.0))


_TOP_KEYS = ("version", "name", "home", "default_speed", "acceptance_radius", "loop", "end",
             "loiter", "geofence", "waypoints", "start_time_gps_s")
GPS_WEEK_S = 604_800.0
_WP_KEYS = ("lat", "lon", "alt", "speed", "acceptance_radius", "name")


def parse_mission(data: Mapping[str, Any], source: str = "<mission>") -> Mission:
    """A :class:`Mission` from the parsed TOML tables ``data``; raises MissionFileError."""
    p = Problems(source)
    _unknown_keys(data, _TOP_KEYS, "", p)
    if "version" in data and (data["version"] != FORMAT_VERSION
                              or isinstance(data["version"], bool)):
        p.add("version", f"unsupported version {data['version']!r} (this reader knows "
                         f"{FORMAT_VERSION})")
    name = data.get("name", "")
    if not isinstance(name, str):
        p.add("name", "must be a string")
        name = ""

    home: Home | None = None
    h = data.get("home")
    if not isinstance(h, Mapping):
        p.add("home", "missing table [home] with lat, lon, alt" if h is None
              else "must be a table with lat, lon, alt")
    else:
        _unknown_keys(h, ("lat", "lon", "alt"), "home", p)
        lat, lon = _latlon(h, "home", p)
        alt = _number(h, "alt", "home", p, lo=ALT_RANGE_M[0], hi=ALT_RANGE_M[1])
        if lat is not None and lon is not None and alt is not None:
            home = Home(lat, lon, alt)

    default_speed = _number(data, "default_speed", "", p, required=False, positive=True)
    start = _number(data, "start_time_gps_s", "", p, required=False, lo=0.0, hi=GPS_WEEK_S)
    acc = _number(data, "acceptance_radius", "", p, required=False, positive=True)
    loop = data.get("loop", False)
    if not isinstance(loop, bool):
        p.add("loop", f"must be true or false, not {loop!r}")
        loop = False
    end = data.get("end", "loiter")
    if end not in END_ACTIONS:
        p.add("end", f"must be one of {', '.join(END_ACTIONS)}, not {end!r}")
        end = "loiter"
    elif loop and "end" in data and end != "loiter":
        p.add("end", f"{end!r} never happens on a route with loop = true")

    loiter = LoiterSpec()
    lt = data.get("loiter")
    if lt is not None:
        if not isinstance(lt, Mapping):
            p.add("loiter", "must be a table")
        else:
            _unknown_keys(lt, ("radius", "direction"), "loiter", p)
            r = _number(lt, "radius", "loiter", p, required=False, positive=True)
            d = lt.get("direction", "cw")
            if d not in ("cw", "ccw"):
                p.add("loiter.direction", f"must be \"cw\" or \"ccw\", not {d!r}")
                d = "cw"
            loiter = LoiterSpec(r if r is not None else DEFAULT_LOITER_RADIUS_M,
                                1 if d == "cw" else -1)

    fence: GeofenceSpec | None = None
    gf = data.get("geofence")
    if gf is not None:
        fence = _parse_fence(gf, p)

    waypoints: list[Waypoint] = []
    wps = data.get("waypoints")
    if wps is None:
        p.add("waypoints", "missing (at least one [[waypoints]] table)")
    elif not isinstance(wps, list) or not all(isinstance(w, Mapping) for w in wps):
        p.add("waypoints", "must be an array of tables ([[waypoints]])")
    elif not wps:
        p.add("waypoints", "needs at least 1 waypoint")
    else:
        for i, w in enumerate(wps):
            where = f"waypoints[{i}]"
            _unknown_keys(w, _WP_KEYS, where, p)
            lat, lon = _latlon(w, where, p)
            alt = _number(w, "alt", where, p, lo=ALT_RANGE_M[0], hi=ALT_RANGE_M[1])
            spd = _number(w, "speed", where, p, required=False, positive=True)
            war = _number(w, "acceptance_radius", where, p, required=False, positive=True)
            wname = w.get("name", "")
            if not isinstance(wname, str):
                p.add(f"{where}.name", "must be a string")
                wname = ""
            if lat is not None and lon is not None and alt is not None:
                waypoints.append(Waypoint(lat, lon, alt, spd, war, wname))
    p.raise_if_any()
    assert home is not None
    mission = Mission(
        home=home, waypoints=tuple(waypoints), default_speed=default_speed,
        acceptance_radius=acc if acc is not None else DEFAULT_ACCEPTANCE_RADIUS_M,
        loop=loop, end=end, loiter=loiter, geofence=fence, name=name, source=source,
        start_time_gps_s=start,
    )
    validate_mission(mission)
    return mission


def _parse_fence(gf: Any, p: Problems) -> GeofenceSpec | None:
    if not isinstance(gf, Mapping):
        p.add("geofence", "must be a table")
        return None
    _unknown_keys(gf, ("polygon", "floor", "ceiling"), "geofence", p)
    floor = _number(gf, "floor", "geofence", p, required=False,
                    lo=ALT_RANGE_M[0], hi=ALT_RANGE_M[1])
    ceiling = _number(gf, "ceiling", "geofence", p, required=False,
                      lo=ALT_RANGE_M[0], hi=ALT_RANGE_M[1])
    poly = gf.get("polygon")
    if poly is None:
        p.add("geofence.polygon", "missing")
        return None
    if not isinstance(poly, list):
        p.add("geofence.polygon", "must be an array of [lat, lon] pairs")
        return None
    pts: list[tuple[float, float]] = []
    ok = True
    for i, pt in enumerate(poly):
        where = f"geofence.polygon[{i}]"
        if not (isinstance(pt, list) and len(pt) == 2):
            p.add(where, f"must be a [lat, lon] pair, not {pt!r}")
            ok = False
            continue
        lat = _number({"lat": pt[0]}, "lat", where, p, lo=-90.0, hi=90.0)
        lon = _number({"lon": pt[1]}, "lon", where, p, lo=-180.0, hi=180.0)
        if lat is None or lon is None:
            ok = False
        else:
            pts.append((lat, lon))
    if not ok:
        return None
    return GeofenceSpec(tuple(pts), floor, ceiling)


_TOML_POS = re.compile(r"^(?P<msg>.*?)\s*\(at line (?P<line>\d+), column (?P<col>\d+)\)\s*$")


def load_toml_mission(path: str | Path) -> Mission:
    """Load a TOML mission file (format in ``docs/mission-format.md``)."""
    src = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise MissionFileError([f"{src}: cannot read: {os_error_text(exc)}"]) from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MissionFileError([f"{src}: not UTF-8 text (byte {exc.start})"]) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_POS.match(str(exc))
        where = f"{src}:{m['line']}:{m['col']}: {m['msg']}" if m else f"{src}: {exc}"
        raise MissionFileError([where]) from exc
    return parse_mission(data, src)


def load_mission(path: str | Path) -> Mission:
    """Load a mission file: ``.plan`` as QGroundControl, anything else as TOML."""
    if str(path).lower().endswith(".plan"):
        return load_qgc_plan(path)
    return load_toml_mission(path)
