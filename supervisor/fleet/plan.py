"""Fleet planning: the aircraft, the formation and the survey of one fleet file turned into
one bundle per aircraft (its ``supervisor.toml``, the formation file, the mission, the
rules) and a summary, all from the same formation and mission.

Besides the bundles it writes ``fleet.json`` (the manifest, with the configuration identity
every heartbeat will carry), the area and ``bench.toml``, the bench scenario that flies the
directory as written (``hil-bench fly DIR``).

Pure apart from reading the fleet file and the area: :func:`plan_fleet` returns the files'
contents by relative path; ``supervisor fleet plan`` writes them (thesis chapter 7: the
operator picks the aircraft, their equipment, the leader and the path, and the configuration
goes to every aircraft).

Fleet file (TOML; paths relative to it)::

    name = "north field"
    [formation]
    kind = "v"                    # a template kind (supervisor.formation.templates)
    spacing = 45.25               # m; default: slots a footprint less the overlap apart
    personal_space = 15.0
    emergency_space = 5.0
    [survey]
    area = "field.toml"           # an area file (supervisor.navigation.area)
    alt = 300.0                   # m AMSL
    swath = 40.0                  # or camera = [width_mm, height_mm, focal_mm]
    overlap = 0.2
    turns = "skip"                # or "bulb": bulb turns between lanes too close to skip
    [[aircraft]]                  # in succession order; the first leads
    id = 0
    name = "alpha"
    channel = "can0"              # its CAN interface (SocketCAN)
    role = "camera"               # equipment, as in the thesis's formation file
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from supervisor.errors import ConfigError
from supervisor.fleet.identity import ConfigId
from supervisor.formation.spec import parse_formation
from supervisor.formation.templates import KINDS, formation_document
from supervisor.model import AircraftLimits
from supervisor.navigation.area import load_area
from supervisor.navigation.formation_pass import pattern_speed, slot_spacing_for
from supervisor.navigation.mission import parse_mission
from supervisor.navigation.mission_write import mission_toml
from supervisor.navigation.pattern_missions import survey_mission
from supervisor.navigation.plan import Mission
from supervisor.navigation.sensor import Sensor, camera, swath
from supervisor.navigation.survey import TURNS


class FleetError(ConfigError):
    """A fleet file or a fleet directory is inconsistent or invalid."""


@dataclass(frozen=True)
class FleetAircraft:
    """One aircraft of the fleet file."""

    aircraft_id: int
    name: str
    channel: str
    role: str


def _need(d: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str,
          src: str) -> Any:
    if key not in d:
        raise FleetError(f"{where}.{key}: missing", src)
    v = d[key]
    if (isinstance(v, bool) and kind is not bool) or not isinstance(v, kind):
        raise FleetError(f"{where}.{key}: wrong type {type(v).__name__}", src)
    return v


def read_fleet(path: str | Path) -> dict[str, Any]:
    """The fleet file's tables; :class:`FleetError` naming it if it does not parse."""
    src = str(path)
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise FleetError(f"cannot read: {exc.strerror or exc}", src) from exc
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise FleetError(str(exc), src) from exc


def fleet_aircraft(data: dict[str, Any], src: str) -> list[FleetAircraft]:
    """The ``[[aircraft]]`` list; duplicate ids or names are errors."""
    raw = data.get("aircraft")
    if not isinstance(raw, list) or len(raw) < 2:
        raise FleetError("aircraft: needs at least 2 [[aircraft]] tables", src)
    out: list[FleetAircraft] = []
    for i, a in enumerate(raw):
        w = f"aircraft[{i}]"
        if not isinstance(a, dict):
            raise FleetError(f"{w}: must be a table", src)
        unknown = set(a) - {"id", "name", "channel", "role"}
        if unknown:
            raise FleetError(f"{w}.{sorted(unknown)[0]}: unknown key", src)
        ac = FleetAircraft(_need(a, "id", int, w, src), _need(a, "name", str, w, src),
                           str(a.get("channel", "can0")), str(a.get("role", "")))
        if not 0 <= ac.aircraft_id <= 15:
            raise FleetError(f"{w}.id: {ac.aircraft_id} is not in [0, 15]", src)
        if not ac.name.strip() or "/" in ac.name:
            raise FleetError(f"{w}.name: {ac.name!r} is not a usable name", src)
        for b in out:
            if b.aircraft_id == ac.aircraft_id:
                raise FleetError(f"{w}.id: duplicate aircraft id {ac.aircraft_id} "
                                 f"(also {b.name!r})", src)
            if b.name == ac.name:
                raise FleetError(f"{w}.name: duplicate name {ac.name!r}", src)
        out.append(ac)
    return out


def _sensor(sv: dict[str, Any], src: str) -> Sensor:
    if ("swath" in sv) == ("camera" in sv):
        raise FleetError("survey: give exactly one of swath or camera", src)
    if "swath" in sv:
        return swath(_need(sv, "swath", (int, float), "survey", src))
    cam = _need(sv, "camera", list, "survey", src)
    if len(cam) != 3:
        raise FleetError("survey.camera: must be [width_mm, height_mm, focal_mm]", src)
    return camera(*cam)


def formation_for(fleet: list[FleetAircraft], kind: str, spacing: float,
                  personal_space: float, emergency_space: float, name: str
                  ) -> dict[str, Any]:
    """The formation document of template ``kind`` with the fleet's names, ids and roles;
    succession in the fleet's order (the first aircraft leads)."""
    doc = formation_document(kind, len(fleet), spacing, personal_space=personal_space,
                             emergency_space=emergency_space, name=name)
    rename = {str(i + 1): a.name for i, a in enumerate(fleet)}
    for d, a in zip(doc["drones"], fleet, strict=True):
        d["name"], d["id"], d["role"] = a.name, a.aircraft_id, a.role
    for g in doc["geometry"]:
        g["drone_name"] = rename[g["drone_name"]]
        g["relative_to"] = rename[g["relative_to"]]
    doc["succession"] = [a.name for a in fleet]
    return doc


#: The bench starts the fleet this far behind the route's first waypoint, on its course (m).
BENCH_RUN_IN_M = 200.0
#: The bench flies this long beyond the route at the pattern speed (the turn home) (s).
BENCH_EXTRA_S = 300.0


def bench_scenario(name: str, leader: str, mission: Mission, swath_m: float,
                   speed: float) -> str:
    """``bench.toml``: the bench scenario that flies this fleet directory as written (each
    aircraft's bundle, its formation, mission and rules: ``hil-bench fly DIR``), starting
    ``BENCH_RUN_IN_M`` behind the first waypoint on the first leg's course, long enough for
    the route at ``speed`` plus ``BENCH_EXTRA_S``."""
    frame = mission.frame()
    pts = [frame.to_enu(w.lat_deg, w.lon_deg, w.alt_m) for w in mission.waypoints]
    (x0, y0, _), (x1, y1, _) = pts[0], pts[1] if len(pts) > 1 else (pts[0][0], pts[0][1] + 1.0, 0.0)
    course = math.atan2(x1 - x0, y1 - y0)
    lat, lon, _ = frame.to_lla(x0 - BENCH_RUN_IN_M * math.sin(course),
                               y0 - BENCH_RUN_IN_M * math.cos(course), 0.0)
    length = BENCH_RUN_IN_M + sum(math.dist(a[:2], b[:2]) for a, b in itertools.pairwise(pts))
    duration = math.ceil((length / speed + BENCH_EXTRA_S) / 10.0) * 10.0
    heading = math.degrees(course) % 360.0
    return (
        f"# fleet {name} on the bench (written by supervisor fleet plan): every aircraft flies\n"
        f"# its own bundle (aircraft-*/supervisor.toml, its formation, mission and rules).\n"
        f"# Fly it with: hil-bench fly <this directory>\n"
        f"name = {json.dumps('fleet ' + name)}\nduration_s = {duration:g}\nseed = 1\n"
        f"algorithm = \"predictive\"\nfdm = \"pointmass\"\njoin_s = 40\n\n"
        f"[fleet]\ndir = \".\"\n\n"
        f"[formation]\nfile = \"aircraft-{leader}/formation.json\"\n\n"
        f"[mission]\nfile = \"aircraft-{leader}/mission.toml\"\narea = \"area.toml\"\n"
        f"swath_m = {swath_m:.6g}\n\n"
        f"[start]\nlat = {float(lat):.7f}\nlon = {float(lon):.7f}\n"
        f"alt = {mission.waypoints[0].alt_m:.6g}\nheading_deg = {heading:.3f}\n"
        f"speed = {speed:.6g}\nstart_error_m = 10.0\n\n"
        f"[leader]\n# what the leader's autopilot flies only if its supervisor's commands stop\n"
        f"legs = [{{ heading_deg = {heading:.3f}, duration_s = {duration:g} }}]\n\n"
        f"[link]\nlatency_s = 0.1\njitter_s = 0.05\nrate_hz = 5.0\n")


def digest(text: str) -> str:
    """A short hash (12 hex digits of SHA-256) naming a file's content."""
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def plan_fleet(path: str | Path) -> tuple[dict[str, str], list[str]]:
    """The fleet directory's files (relative path -> text) and the summary's lines.

    Raises :class:`FleetError` (or the mission's and formation's errors) naming the file.
    """
    src = str(path)
    data = read_fleet(path)
    unknown = set(data) - {"name", "formation", "survey", "aircraft"}
    if unknown:
        raise FleetError(f"{sorted(unknown)[0]}: unknown key", src)
    fleet = fleet_aircraft(data, src)
    f = data.get("formation")
    sv = data.get("survey")
    if not isinstance(f, dict) or not isinstance(sv, dict):
        raise FleetError("needs [formation] and [survey] tables", src)
    kind = _need(f, "kind", str, "formation", src)
    if kind not in KINDS:
        raise FleetError(f"formation.kind: {kind!r} is not one of {', '.join(KINDS)}", src)
    base = Path(path).parent
    area_path = base / _need(sv, "area", str, "survey", src)
    area = load_area(area_path)
    alt = float(_need(sv, "alt", (int, float), "survey", src))
    overlap = float(sv.get("overlap", 0.2))
    sensor = _sensor(sv, src)
    across, _ = sensor.footprint(alt - area.ground_alt_m)
    spacing = float(f.get("spacing", slot_spacing_for(across, overlap, kind)))
    name = str(data.get("name", Path(path).stem))
    fdoc = formation_for(fleet, kind, spacing, float(f.get("personal_space", 15.0)),
                         float(f.get("emergency_space", 5.0)), f"{kind}_{len(fleet)}")
    ftext = json.dumps(fdoc, indent=2) + "\n"
    formation = parse_formation(ftext, f"{src}: formation")
    limits = AircraftLimits()
    turns = sv.get("turns", "skip")
    if turns not in TURNS:
        raise FleetError(f"survey.turns: {turns!r} is not one of {', '.join(TURNS)}", src)
    pm = survey_mission(area, formation, limits, sensor, alt, side_overlap=overlap,
                        speed=pattern_speed(limits), out_name="mission.toml", turns=turns)
    mtext = mission_toml(pm.data, f"fleet {name}: survey of {area.name or area.source}")
    from supervisor.app import SHIPPED_RULES

    # the rules and their test cases, so 'supervisor rules test' checks the deployed copy
    rules = {p.name: p.read_text(encoding="utf-8") for p in sorted(SHIPPED_RULES.glob("*.clp"))}
    rules.update({f"tests/{p.name}": p.read_text(encoding="utf-8")
                  for p in sorted((SHIPPED_RULES / "tests").glob("*.toml"))})
    files: dict[str, str] = {}
    home = [area.home.lat_deg, area.home.lon_deg, area.home.alt_m]
    for a in fleet:
        d = f"aircraft-{a.name}"
        files[f"{d}/supervisor.toml"] = (
            f"# fleet {name}: aircraft {a.name} (written by supervisor fleet plan)\n"
            f"[aircraft]\nname = {json.dumps(a.name)}\nid = {a.aircraft_id}\n"
            f"home = {json.dumps(home)}\n\n"
            f"[can]\ninterface = \"socketcan\"\nchannel = {json.dumps(a.channel)}\n\n"
            f"[formation]\nfile = \"formation.json\"\ndrone = {json.dumps(a.name)}\n\n"
            f"[mission]\nfile = \"mission.toml\"\n\n[rules]\ndir = \"rules\"\n")
        files[f"{d}/formation.json"] = ftext
        files[f"{d}/mission.toml"] = mtext
        for rn, rt in rules.items():
            files[f"{d}/rules/{rn}"] = rt
    # what every aircraft's SUP_OwnConfig will carry (supervisor.fleet.identity)
    cid = ConfigId.of(formation, parse_mission(tomllib.loads(mtext), f"{src}: mission"))
    manifest = {"name": name, "formation": digest(ftext), "mission": digest(mtext),
                "config_id": {"formation": f"{cid.formation:06x}",
                              "mission": f"{cid.mission:06x}"},
                "aircraft": [{"id": a.aircraft_id, "name": a.name, "channel": a.channel,
                              "role": a.role} for a in fleet]}
    files["fleet.json"] = json.dumps(manifest, indent=2) + "\n"
    files["area.toml"] = area_path.read_text(encoding="utf-8")
    files["bench.toml"] = bench_scenario(name, fleet[0].name, pm.mission, across,
                                         pattern_speed(limits))
    summary = [f"fleet {name}: {len(fleet)} aircraft, {kind} at {spacing:.1f} m, leader "
               f"{fleet[0].name}; formation {manifest['formation']}, mission "
               f"{manifest['mission']}", *pm.summary]
    summary.append(f"  in flight every heartbeat's SUP_OwnConfig says {cid}")
    summary += [f"  {a.name}: id {a.aircraft_id}, {a.channel}, {a.role or '-'}" for a in fleet]
    files["summary.txt"] = "\n".join(summary) + "\n"
    return files, summary
