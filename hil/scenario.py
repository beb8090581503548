"""Bench scenarios: TOML files in ``hil/scenarios/``, checked field by field.

A scenario names the formation (a template or a formation file), where the aircraft start,
what the leader's own autopilot flies (legs of heading, altitude and duration), the radio
link (latency, jitter, loss, range), wind, and faults to inject. Strict: unknown keys are
errors that name the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from supervisor.errors import ScenarioError

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


@dataclass(frozen=True, slots=True)
class Leg:
    """One leg of the leader's own plan: fly ``heading`` for ``duration_s``, climbing at
    ``climb_rate`` (m/s) or holding ``altitude`` (m above the start)."""

    heading_deg: float
    duration_s: float
    climb_rate: float = 0.0
    speed: float | None = None


@dataclass(frozen=True, slots=True)
class Fault:
    """A fault injected at ``at_s``: ``leader_lost`` (the leader's radio goes silent),
    ``blackout`` (no radio until ``until_s``), ``gps_noise`` (sigma ``value`` m from then on),
    ``kill_supervisor`` (aircraft ``aircraft`` stops its supervisor until ``until_s``)."""

    kind: str
    at_s: float
    until_s: float = math.inf
    aircraft: int | None = None
    value: float = 0.0


@dataclass(frozen=True, slots=True)
class Scenario:
    """A validated bench scenario."""

    name: str
    source: str
    duration_s: float
    seed: int
    formation_kind: str | None
    formation_file: Path | None
    count: int
    spacing: float
    altitude_step: float
    personal_space: float
    emergency_space: float
    algorithm: str
    lat: float
    lon: float
    alt: float
    heading_deg: float
    speed: float
    start_error_m: float
    legs: tuple[Leg, ...]
    latency_s: float
    jitter_s: float
    loss: float
    range_m: float
    radio_hz: float
    wind_ned: tuple[float, float, float]
    turbulence: float
    faults: tuple[Fault, ...] = field(default_factory=tuple)
    fdm: str = "jsbsim"
    join_s: float = 60.0
    leader_turn: float | str = "formation"

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``compare`` swaps the algorithm)."""
        from dataclasses import replace

        return replace(self, **changes)


_TOP = {"name", "duration_s", "seed", "algorithm", "fdm", "join_s", "formation", "start",
        "leader", "link", "wind", "faults"}
_FORMATION = {"template", "file", "count", "spacing", "altitude_step", "personal_space",
              "emergency_space"}
_START = {"lat", "lon", "alt", "heading_deg", "speed", "start_error_m"}
_LEADER = {"legs", "turn_rate_deg_s"}
_LEG = {"heading_deg", "duration_s", "climb_rate", "speed"}
_LINK = {"latency_s", "jitter_s", "loss", "range_m", "rate_hz"}
_WIND = {"north", "east", "down", "turbulence"}
_FAULT = {"kind", "at_s", "until_s", "aircraft", "value"}
FAULT_KINDS = ("leader_lost", "blackout", "gps_noise", "kill_supervisor")
TEMPLATES = ("line_astern", "v", "box", "finger_right", "finger_left", "echelon_right",
             "echelon_left")


class _P:
    def __init__(self, src: str) -> None:
        self.src = src
        self.problems: list[str] = []

    def keys(self, table: Any, allowed: set[str], where: str) -> dict[str, Any]:
        if not isinstance(table, dict):
            self.problems.append(f"{where}: must be a table")
            return {}
        for k in table:
            if k not in allowed:
                self.problems.append(f"{where}.{k}: unknown key" if where else f"{k}: unknown key")
        return table

    def num(self, table: dict[str, Any], key: str, where: str, default: float | None,
            lo: float = -math.inf, hi: float = math.inf) -> float:
        v = table.get(key, default)
        name = f"{where}.{key}" if where else key
        if v is None:
            self.problems.append(f"{name}: required")
            return 0.0
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            self.problems.append(f"{name}: must be a finite number, got {v!r}")
            return 0.0
        if not lo <= v <= hi:
            self.problems.append(f"{name}: {v:g} is not in [{lo:g}, {hi:g}]")
        return float(v)


def parse_scenario(data: dict[str, Any], source: str) -> Scenario:
    """Validate parsed TOML ``data`` read from ``source``."""
    p = _P(source)
    p.keys(data, _TOP, "")
    f = p.keys(data.get("formation", {}), _FORMATION, "formation")
    kind = f.get("template")
    ffile = f.get("file")
    if (kind is None) == (ffile is None):
        p.problems.append("formation: give exactly one of template or file")
    if kind is not None and kind not in TEMPLATES:
        p.problems.append(f"formation.template: {kind!r} is not one of {', '.join(TEMPLATES)}")
    ffile_path = None
    if ffile is not None:
        ffile_path = Path(ffile)
        if not ffile_path.is_absolute():
            ffile_path = Path(source).parent / ffile_path
        if not ffile_path.is_file():
            p.problems.append(f"formation.file: {ffile_path} does not exist")
    s = p.keys(data.get("start", {}), _START, "start")
    leader = p.keys(data.get("leader", {}), _LEADER, "leader")
    legs_raw = leader.get("legs", [])
    turn: float | str = leader.get("turn_rate_deg_s", "formation")
    if isinstance(turn, str):
        if turn not in ("formation", "autopilot"):
            p.problems.append(f"leader.turn_rate_deg_s: {turn!r} is not a number, "
                              "'formation' or 'autopilot'")
    else:
        turn = p.num(leader, "turn_rate_deg_s", "leader", None, 0.1, 60.0)
    legs = []
    if not isinstance(legs_raw, list) or not legs_raw:
        p.problems.append("leader.legs: need at least one leg")
        legs_raw = []
    for i, leg in enumerate(legs_raw):
        w = f"leader.legs[{i}]"
        t = p.keys(leg, _LEG, w)
        spd = t.get("speed")
        legs.append(Leg(p.num(t, "heading_deg", w, None, 0, 360),
                        p.num(t, "duration_s", w, None, 0.1, 36000),
                        p.num(t, "climb_rate", w, 0.0, -5, 5),
                        p.num(t, "speed", w, 0.0, 10, 40) if spd is not None else None))
    link = p.keys(data.get("link", {}), _LINK, "link")
    wind = p.keys(data.get("wind", {}), _WIND, "wind")
    faults = []
    raw_faults = data.get("faults", [])
    if not isinstance(raw_faults, list):
        p.problems.append("faults: must be an array of tables ([[faults]])")
        raw_faults = []
    for i, fl in enumerate(raw_faults):
        w = f"faults[{i}]"
        t = p.keys(fl, _FAULT, w)
        k = t.get("kind")
        if k not in FAULT_KINDS:
            p.problems.append(f"{w}.kind: {k!r} is not one of {', '.join(FAULT_KINDS)}")
        ac = t.get("aircraft")
        if ac is not None and (not isinstance(ac, int) or isinstance(ac, bool)):
            p.problems.append(f"{w}.aircraft: must be an integer aircraft id, got {ac!r}")
        faults.append(Fault(str(k), p.num(t, "at_s", w, None, 0),
                            p.num(t, "until_s", w, math.inf, 0) if "until_s" in t else math.inf,
                            int(ac) if isinstance(ac, int) else None,
                            p.num(t, "value", w, 0.0, 0)))
    algorithm = data.get("algorithm", "predictive")
    if algorithm not in ("predictive", "thesis"):
        p.problems.append(f"algorithm: {algorithm!r} is not predictive or thesis")
    fdm = data.get("fdm", "jsbsim")
    if fdm not in ("jsbsim", "pointmass"):
        p.problems.append(f"fdm: {fdm!r} is not jsbsim or pointmass")
    seed = data.get("seed", 1)
    if not isinstance(seed, int) or isinstance(seed, bool):
        p.problems.append("seed: must be an integer")
        seed = 1
    count = f.get("count", 3)
    if not isinstance(count, int) or not 2 <= count <= 16:
        p.problems.append(f"formation.count: {count!r} is not an integer in [2, 16]")
        count = 3
    sc = Scenario(
        name=str(data.get("name", Path(source).stem)), source=source,
        duration_s=p.num(data, "duration_s", "", 180.0, 1.0, 36000.0), seed=seed,
        formation_kind=kind, formation_file=ffile_path, count=count,
        spacing=p.num(f, "spacing", "formation", 40.0, 5.0, 2000.0),
        altitude_step=p.num(f, "altitude_step", "formation", 0.0, -100.0, 100.0),
        personal_space=p.num(f, "personal_space", "formation", 20.0, 1.0, 500.0),
        emergency_space=p.num(f, "emergency_space", "formation", 10.0, 1.0, 500.0),
        algorithm=str(algorithm),
        lat=p.num(s, "lat", "start", 45.27, -89.0, 89.0),
        lon=p.num(s, "lon", "start", 27.96, -180.0, 180.0),
        alt=p.num(s, "alt", "start", 300.0, 0.0, 5000.0),
        heading_deg=p.num(s, "heading_deg", "start", 45.0, 0.0, 360.0),
        speed=p.num(s, "speed", "start", 20.0, 12.0, 35.0),
        start_error_m=p.num(s, "start_error_m", "start", 30.0, 0.0, 2000.0),
        legs=tuple(legs),
        latency_s=p.num(link, "latency_s", "link", 0.1, 0.0, 20.0),
        jitter_s=p.num(link, "jitter_s", "link", 0.0, 0.0, 5.0),
        loss=p.num(link, "loss", "link", 0.0, 0.0, 1.0),
        range_m=p.num(link, "range_m", "link", 5000.0, 10.0, 1e6),
        radio_hz=p.num(link, "rate_hz", "link", 5.0, 0.2, 10.0),
        wind_ned=(p.num(wind, "north", "wind", 0.0, -30, 30), p.num(wind, "east", "wind", 0.0,
                                                                    -30, 30),
                  p.num(wind, "down", "wind", 0.0, -5, 5)),
        turbulence=p.num(wind, "turbulence", "wind", 0.0, 0.0, 7.0),
        faults=tuple(faults), fdm=str(fdm),
        join_s=p.num(data, "join_s", "", 60.0, 0.0, 3600.0),
        leader_turn=turn,
    )
    if p.problems:
        raise ScenarioError("\n".join(f"{source}: {x}" for x in p.problems))
    return sc


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A scenario path, or the name of a shipped one (``v3`` → hil/scenarios/v3.toml)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if shipped.is_file():
        return shipped
    known = ", ".join(sorted(x.stem for x in SCENARIO_DIR.glob("*.toml")))
    raise ScenarioError(f"{name_or_path}: no such scenario file or shipped scenario "
                        f"(shipped: {known})")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read and validate a scenario file (or a shipped scenario by name)."""
    path = resolve_scenario(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"TOML syntax error: {exc}", str(path)) from exc
    return parse_scenario(data, str(path))
