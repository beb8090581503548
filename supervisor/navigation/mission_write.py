"""Missions written out: our TOML mission format and a QGroundControl ``.plan``.

Patterns build a mission as the tables a mission file holds (:func:`mission_data`), which
go through the same strict loader as a file (:func:`supervisor.navigation.mission
.parse_mission`), so that what is written is what ``supervisor mission check`` accepts.
``.plan`` output is what :mod:`supervisor.navigation.qgc` imports: a takeoff-free list of
``NAV_WAYPOINT`` items at AMSL altitudes (frame 0), a speed item, a return-to-launch item for
``end = "return_home"``, and the fence as one inclusion polygon. QGroundControl has no
"loiter at the end" item our importer takes, so an orbit's ``[loiter]`` is not in the plan
(QGC shows the centre waypoint).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from supervisor.geodesy import LocalFrame
from supervisor.navigation.plan import Home, Mission
from supervisor.tomlwrite import toml_value


def mission_data(home: Home, frame: LocalFrame, points: Sequence[tuple[float, float]],
                 alt_m: float, *, name: str = "", speed: float | None = None,
                 loop: bool = False, end: str = "loiter",
                 loiter: tuple[float, str] | None = None,
                 fence: Sequence[tuple[float, float]] | None = None,
                 floor: float | None = None, ceiling: float | None = None,
                 acceptance_radius: float | None = None) -> dict[str, Any]:
    """The tables of a mission file for local ``points`` (m) flown at ``alt_m`` AMSL;
    ``fence`` in local metres too (converted to latitude and longitude)."""
    def ll(x: float, y: float, alt: float) -> tuple[float, float]:
        lat, lon, _ = frame.to_lla(x, y, alt - frame.alt0_m)
        return round(float(lat), 8), round(float(lon), 8)

    data: dict[str, Any] = {"version": 1}
    if name:
        data["name"] = name
    if speed is not None:
        data["default_speed"] = round(speed, 2)
    if acceptance_radius is not None:
        data["acceptance_radius"] = acceptance_radius
    if loop:
        data["loop"] = True
    else:
        data["end"] = end
    data["home"] = {"lat": home.lat_deg, "lon": home.lon_deg, "alt": home.alt_m}
    if loiter is not None:
        data["loiter"] = {"radius": loiter[0], "direction": loiter[1]}
    if fence is not None:
        gf: dict[str, Any] = {"polygon": [list(ll(x, y, alt_m)) for x, y in fence]}
        if floor is not None:
            gf["floor"] = floor
        if ceiling is not None:
            gf["ceiling"] = ceiling
        data["geofence"] = gf
    wps = []
    for x, y in points:
        lat, lon = ll(x, y, alt_m)
        wps.append({"lat": lat, "lon": lon, "alt": alt_m})
    data["waypoints"] = wps
    return data


def mission_toml(data: Mapping[str, Any], comment: str = "") -> str:
    """The mission tables ``data`` (from :func:`mission_data`) as TOML text."""
    lines = [f"# {c}" for c in comment.splitlines()]
    for k, v in data.items():
        if not isinstance(v, Mapping) and k != "waypoints":
            lines.append(f"{k} = {toml_value(v)}")
    for k, v in data.items():
        if isinstance(v, Mapping):
            lines += ["", f"[{k}]"]
            lines += [f"{kk} = {toml_value(vv)}" for kk, vv in v.items()]
    for wp in data.get("waypoints", []):
        lines += ["", "[[waypoints]]"]
        lines += [f"{kk} = {toml_value(vv)}" for kk, vv in wp.items()]
    return "\n".join(lines) + "\n"


def mission_plan(mission: Mission, vehicle_speed: float | None = None) -> dict[str, Any]:
    """``mission`` as a QGroundControl plan document (``json.dumps`` it)."""
    items: list[dict[str, Any]] = []
    jump = 1
    speed = mission.default_speed or vehicle_speed
    if speed is not None:
        items.append({"type": "SimpleItem", "autoContinue": True, "command": 178,
                      "doJumpId": jump, "frame": 2,
                      "params": [1, speed, -1, 0, 0, 0, 0]})
        jump += 1
    for i, wp in enumerate(mission.waypoints):
        acc = mission.acceptance_of(i)
        items.append({"type": "SimpleItem", "autoContinue": True, "command": 16,
                      "doJumpId": jump, "frame": 0,
                      "params": [0, acc, 0, None, wp.lat_deg, wp.lon_deg, wp.alt_m]})
        jump += 1
    if mission.end == "return_home":
        items.append({"type": "SimpleItem", "autoContinue": True, "command": 20,
                      "doJumpId": jump, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0]})
    polygons = []
    if mission.geofence is not None:
        polygons.append({"inclusion": True, "version": 1,
                         "polygon": [[lat, lon] for lat, lon in mission.geofence.polygon]})
    h = mission.home
    return {
        "fileType": "Plan", "version": 1, "groundStation": "uav-formation-supervisor",
        "mission": {"version": 2, "firmwareType": 0, "vehicleType": 1,
                    "cruiseSpeed": speed if speed is not None else 20.0, "hoverSpeed": 5,
                    "plannedHomePosition": [h.lat_deg, h.lon_deg, h.alt_m], "items": items},
        "geoFence": {"version": 2, "circles": [], "polygons": polygons},
        "rallyPoints": {"version": 2, "points": []},
    }
