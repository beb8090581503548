"""Bench scenarios: TOML files in ``hil/scenarios/``, checked field by field.

A scenario names the formation (a template or a formation file), where the aircraft start,
what the leader's own autopilot flies (legs of heading or relative turn, altitude and
duration), the radio link (latency, jitter, loss, range), the weather (steady wind, a
schedule of wind changes, gusts, turbulence), how each autopilot behaves when the
supervisor's commands stop, and faults to inject. Strict: unknown keys are errors that name
the file and the key. The format is documented in ``docs/bench-scenarios.md``.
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
    """One leg of the leader's own plan: fly ``heading_deg`` (true) for ``duration_s``,
    climbing at ``climb_rate`` (m/s) or to ``altitude`` (m above the start, at the climb
    limit), at ``speed`` (m/s; None: the start speed).

    The turn onto the leg goes the shortest way unless ``turn`` says ``"left"`` or
    ``"right"``; ``turn_deg`` (signed, + right, any size) gives the turn relative to the
    previous leg's heading instead, and then ``heading_deg`` is where that turn ends.
    """

    heading_deg: float
    duration_s: float
    climb_rate: float = 0.0
    speed: float | None = None
    altitude: float | None = None
    turn: str | None = None
    turn_deg: float | None = None


@dataclass(frozen=True, slots=True)
class WindChange:
    """From ``at_s`` the steady wind ramps linearly over ``ramp_s`` to ``(north, east)`` m/s
    (the direction the air moves to)."""

    at_s: float
    north: float
    east: float
    ramp_s: float = 10.0


@dataclass(frozen=True, slots=True)
class AutopilotSettings:
    """How the bench's autopilots treat the supervisor's commands: a command older than
    ``command_timeout_s`` is stale, and the autopilot then does ``on_timeout``
    (``continue``: hold the last targets; ``loiter``: circle the point where it timed out,
    right-hand, radius ``loiter_radius_m``; ``own_plan``: fly the scenario's legs as
    scheduled). ``per_aircraft`` overrides ``on_timeout`` for some aircraft ids."""

    command_timeout_s: float = 1.0
    on_timeout: str = "own_plan"
    loiter_radius_m: float = 150.0
    per_aircraft: tuple[tuple[int, str], ...] = ()

    def on_timeout_for(self, aircraft_id: int) -> str:
        """The timeout behaviour of ``aircraft_id``."""
        return dict(self.per_aircraft).get(aircraft_id, self.on_timeout)


@dataclass(frozen=True, slots=True)
class OperatorEvent:
    """An operator's command sent at ``at_s`` as a ``GND_OperatorCommand`` frame (with its
    E2E protection, three times with one sequence number, as the ground radio does):
    ``command`` one of ``OPERATOR_COMMANDS``; ``formation`` the template kind for
    ``change-formation``; ``aircraft`` the new leader for ``change-leader``, else the
    target (None: every aircraft)."""

    at_s: float
    command: str
    formation: str | None = None
    aircraft: int | None = None


@dataclass(frozen=True, slots=True)
class Fault:
    """A fault injected at ``at_s``: ``leader_lost`` (the leader's radio, or aircraft
    ``aircraft``'s, goes silent until ``until_s``), ``blackout`` (no radio until ``until_s``),
    ``gps_noise`` (sigma ``value`` m until ``until_s``), ``kill_supervisor`` (aircraft
    ``aircraft`` stops its supervisor until ``until_s``), ``gps_error`` (until ``until_s``: a
    constant offset ``bias_m`` in a direction drawn from the seed, or
    ``bias_north_m``/``bias_east_m``; a random walk of ``random_walk`` m/sqrt(s); white noise
    of sigma ``noise`` m), ``battery_drain`` (the reported battery falls ``value`` percent per
    second more than the flight model's until ``until_s``), ``gps_fix_loss`` (no GPS fix
    reported until ``until_s``), ``config_mismatch`` (aircraft ``aircraft``'s supervisor is
    started with the formation at ``value`` times its spacing, default 1.25: a bundle left from
    another deployment; ``at_s`` must be 0). ``aircraft`` None: every aircraft. Each kind
    honours the
    keys of ``FAULT_KEYS`` and refuses the others."""

    kind: str
    at_s: float
    until_s: float = math.inf
    aircraft: int | None = None
    value: float = 0.0
    bias_m: float = 0.0
    bias_north_m: float | None = None
    bias_east_m: float | None = None
    random_walk: float = 0.0
    noise: float = 0.0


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
    #: what the leader announces of its turns (``[leader] intent``, ``hil.announce``):
    #: ``on`` (its plan), ``off`` (nothing: followers as before intent), ``lie`` (each turn
    #: announced the other way round)
    leader_intent: str = "on"
    wind_changes: tuple[WindChange, ...] = ()
    gust_speed: float = 0.0
    gust_period_s: float = 0.0
    #: ``[wind] turbulence_model`` (:data:`TURBULENCE_MODELS`)
    turbulence_model: str = "field"
    autopilot: AutopilotSettings = AutopilotSettings()
    #: fly the formation around a virtual leader (``[formation] virtual_leader = true``):
    #: the leader's legs become the shared mission, every aircraft a follower
    virtual_leader: bool = False
    #: ``[mission] file``: the route the leader's supervisor navigation flies (every
    #: supervisor has it, for succession and the fence); None: the leader flies ``legs``
    mission_file: Path | None = None
    #: ``[mission] area``: the area file the coverage metric measures (with ``swath_m``)
    area_file: Path | None = None
    #: ``[mission] swath_m``: each aircraft's footprint across its track (m), for coverage
    swath_m: float | None = None
    #: ``[[operator]]``: the operator's commands, in time order
    operator: tuple[OperatorEvent, ...] = ()
    #: ``[fleet] dir``: a fleet directory (``supervisor fleet plan``): each aircraft's
    #: supervisor runs with its bundle (``aircraft-<name>/supervisor.toml``: its formation,
    #: mission and rules files) instead of the bench's own config
    fleet_dir: Path | None = None

    def with_(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (``compare`` swaps the algorithm)."""
        from dataclasses import replace

        return replace(self, **changes)


_TOP = {"name", "duration_s", "seed", "algorithm", "fdm", "join_s", "formation", "start",
        "leader", "link", "wind", "faults", "autopilot", "mission", "operator", "fleet"}
_OPERATOR = {"at_s", "command", "formation", "aircraft"}
OPERATOR_COMMANDS = ("agent-on", "agent-off", "return-home", "change-formation",
                     "change-leader", "resume", "loiter-here")
_MISSION = {"file", "area", "swath_m"}
_FORMATION = {"template", "file", "count", "spacing", "altitude_step", "personal_space",
              "emergency_space", "virtual_leader"}
_START = {"lat", "lon", "alt", "heading_deg", "speed", "start_error_m"}
_LEADER = {"legs", "turn_rate_deg_s", "intent"}
_LEG = {"heading_deg", "duration_s", "climb_rate", "speed", "altitude", "turn", "turn_deg"}
_LINK = {"latency_s", "jitter_s", "loss", "range_m", "rate_hz"}
_WIND = {"north", "east", "down", "turbulence", "turbulence_model", "from_deg", "speed", "changes",
         "gust_speed", "gust_period_s"}
#: ``[wind] turbulence_model``: ``field``, one frozen turbulence field in the air mass that
#: every aircraft flies through (``hil.turbulence``); ``jsbsim``, JSBSim's Milspec turbulence,
#: an independent random stream per aircraft (unrelated gusts 40 m apart: a stress case)
TURBULENCE_MODELS = ("field", "jsbsim")
_WIND_CHANGE = {"at_s", "north", "east", "from_deg", "speed", "ramp_s"}
_AUTOPILOT = {"command_timeout_s", "on_timeout", "loiter_radius_m", "aircraft"}
_AUTOPILOT_AC = {"id", "on_timeout"}
ON_TIMEOUT = ("continue", "loiter", "own_plan")
_FAULT = {"kind", "at_s", "until_s", "aircraft", "value", "bias_m", "bias_north_m",
          "bias_east_m", "random_walk", "noise"}
_GPS_ERROR_KEYS = {"bias_m", "bias_north_m", "bias_east_m", "random_walk", "noise"}
#: Every fault kind and the keys it honours (beyond ``kind`` and ``at_s``); any other key is
#: refused, so a fault never looks stronger than it is. ``REQUIRED`` keys must be given.
FAULT_KEYS: dict[str, frozenset[str]] = {
    "leader_lost": frozenset({"until_s", "aircraft"}),
    "blackout": frozenset({"until_s"}),
    "gps_noise": frozenset({"until_s", "aircraft", "value"}),
    "kill_supervisor": frozenset({"until_s", "aircraft"}),
    "gps_error": frozenset({"until_s", "aircraft"} | _GPS_ERROR_KEYS),
    "battery_drain": frozenset({"until_s", "aircraft", "value"}),
    "gps_fix_loss": frozenset({"until_s", "aircraft"}),
    "config_mismatch": frozenset({"aircraft", "value"}),
}
REQUIRED_FAULT_KEYS: dict[str, tuple[str, ...]] = {
    "gps_noise": ("value",), "kill_supervisor": ("aircraft",), "battery_drain": ("value",),
    "config_mismatch": ("aircraft",),
}
FAULT_KINDS = tuple(FAULT_KEYS)
TEMPLATES = ("line_astern", "v", "box", "finger_right", "finger_left", "echelon_right",
             "echelon_left", "line_abreast")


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

    def choice(self, table: dict[str, Any], key: str, where: str, default: str | None,
               options: tuple[str, ...]) -> str:
        v = table.get(key, default)
        if v is None:
            self.problems.append(f"{where}.{key}: required")
            return options[0]
        if v not in options:
            self.problems.append(f"{where}.{key}: {v!r} is not one of {', '.join(options)}")
            return options[0]
        return str(v)

    def wind(self, table: dict[str, Any], where: str, required: bool = False
             ) -> tuple[float, float]:
        """A horizontal wind (north, east) m/s, given as ``north``/``east`` (where the air
        goes) or meteorologically as ``from_deg`` (true, where it blows from) and ``speed``."""
        vec = "north" in table or "east" in table
        met = "from_deg" in table or "speed" in table
        if vec and met:
            self.problems.append(f"{where}.from_deg: give north/east or from_deg/speed, "
                                 "not both")
            return 0.0, 0.0
        if met:
            frm = self.num(table, "from_deg", where, None, 0.0, 360.0)
            spd = self.num(table, "speed", where, None, 0.0, 40.0)
            return (-spd * math.cos(math.radians(frm)), -spd * math.sin(math.radians(frm)))
        if required and not vec:
            self.problems.append(f"{where}: give north/east or from_deg/speed")
        n = self.num(table, "north", where, 0.0, -30, 30)
        e = self.num(table, "east", where, 0.0, -30, 30)
        if math.hypot(n, e) > 40.0:
            self.problems.append(f"{where}: wind of {math.hypot(n, e):.1f} m/s is over 40 m/s")
        return n, e


def _mission_table(p: _P, table: Any, source: str
                   ) -> tuple[Path | None, Path | None, float | None]:
    """``[mission]``: the leader's mission file, the area and footprint for coverage;
    paths relative to the scenario file."""
    if table is None:
        return None, None, None
    m = p.keys(table, _MISSION, "mission")
    paths: list[Path | None] = []
    for key in ("file", "area"):
        v = m.get(key)
        if v is None:
            paths.append(None)
            continue
        if not isinstance(v, str):
            p.problems.append(f"mission.{key}: must be a file name, got {v!r}")
            paths.append(None)
            continue
        path = Path(v) if Path(v).is_absolute() else Path(source).parent / v
        if not path.is_file():
            p.problems.append(f"mission.{key}: {path} does not exist")
        paths.append(path)
    if paths[0] is None:
        p.problems.append("mission.file: required in [mission]")
    swath = p.num(m, "swath_m", "mission", None, 1.0, 5000.0) if "swath_m" in m else None
    if (paths[1] is None) != (swath is None):
        p.problems.append("mission: give area and swath_m together (the coverage metric "
                          "needs both)")
    return paths[0], paths[1], swath


def _fleet_dir(p: _P, raw: Any, source: str) -> Path | None:
    """``[fleet] dir``: a directory ``supervisor fleet plan`` wrote (it has ``fleet.json``)."""
    if raw is None:
        return None
    t = p.keys(raw, {"dir"}, "fleet")
    v = t.get("dir")
    if not isinstance(v, str):
        p.problems.append(f"fleet.dir: must be a directory name, got {v!r}")
        return None
    path = Path(v) if Path(v).is_absolute() else Path(source).parent / v
    if not (path / "fleet.json").is_file():
        p.problems.append(f"fleet.dir: {path} is not a fleet directory (no fleet.json: "
                          "write one with supervisor fleet plan)")
        return None
    return path


def _operator_events(p: _P, raw: Any) -> tuple[OperatorEvent, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        p.problems.append("operator: must be an array of tables ([[operator]])")
        return ()
    out = []
    for i, ev in enumerate(raw):
        w = f"operator[{i}]"
        t = p.keys(ev, _OPERATOR, w)
        cmd = p.choice(t, "command", w, None, OPERATOR_COMMANDS)
        kind = t.get("formation")
        if cmd == "change-formation":
            if kind not in TEMPLATES:
                p.problems.append(f"{w}.formation: {kind!r} is not one of "
                                  f"{', '.join(TEMPLATES)}")
        elif kind is not None:
            p.problems.append(f"{w}.formation: only for command = \"change-formation\"")
        ac = t.get("aircraft")
        if ac is not None and (isinstance(ac, bool) or not isinstance(ac, int)
                               or not 0 <= ac <= 15):
            p.problems.append(f"{w}.aircraft: must be an aircraft id 0..15, got {ac!r}")
            ac = None
        if cmd == "change-leader" and ac is None:
            p.problems.append(f"{w}.aircraft: required (the new leader)")
        out.append(OperatorEvent(p.num(t, "at_s", w, None, 0.0, 36000.0), cmd,
                                 kind if isinstance(kind, str) else None, ac))
    return tuple(sorted(out, key=lambda e: e.at_s))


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
    mission_file, area_file, swath_m = _mission_table(p, data.get("mission"), source)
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
    # a turn_deg leg turns from the previous leg's heading (the first from the start's)
    h0 = data.get("start", {}).get("heading_deg", 45.0) if isinstance(data.get("start"),
                                                                       dict) else 45.0
    heading = float(h0) % 360.0 if isinstance(h0, int | float) and not isinstance(h0, bool) \
        and math.isfinite(h0) else 45.0
    for i, leg in enumerate(legs_raw):
        w = f"leader.legs[{i}]"
        t = p.keys(leg, _LEG, w)
        spd = t.get("speed")
        leg_turn = t.get("turn")
        if leg_turn is not None and leg_turn not in ("left", "right"):
            p.problems.append(f"{w}.turn: {leg_turn!r} is not \"left\" or \"right\"")
            leg_turn = None
        turn_deg = None
        if "turn_deg" in t:
            turn_deg = p.num(t, "turn_deg", w, None, -3600.0, 3600.0)
            if "heading_deg" in t:
                p.problems.append(f"{w}.turn_deg: give heading_deg or turn_deg, not both")
            if leg_turn is not None:
                p.problems.append(f"{w}.turn: turn_deg is signed (+ right): no turn with it")
            heading = (heading + turn_deg) % 360.0
        else:
            heading = p.num(t, "heading_deg", w, None, 0, 360)
        altitude = None
        if "altitude" in t:
            altitude = p.num(t, "altitude", w, None, -1000.0, 5000.0)
            if "climb_rate" in t:
                p.problems.append(f"{w}.altitude: give climb_rate or altitude, not both")
        legs.append(Leg(heading,
                        p.num(t, "duration_s", w, None, 0.1, 36000),
                        p.num(t, "climb_rate", w, 0.0, -5, 5),
                        p.num(t, "speed", w, 0.0, 10, 40) if spd is not None else None,
                        altitude, leg_turn, turn_deg))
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
        if k in FAULT_KEYS:
            for key in sorted(set(t) - FAULT_KEYS[k] - {"kind", "at_s"}):
                p.problems.append(f"{w}.{key}: not a key of kind = \"{k}\" (its keys: "
                                  f"{', '.join(sorted(FAULT_KEYS[k]))})")
            for key in REQUIRED_FAULT_KEYS.get(k, ()):
                if key not in t:
                    p.problems.append(f"{w}.{key}: required for kind = \"{k}\"")
        at = p.num(t, "at_s", w, None, 0)
        until = p.num(t, "until_s", w, math.inf, 0) if "until_s" in t else math.inf
        if until <= at:
            p.problems.append(f"{w}.until_s: {until:g} is not after at_s {at:g}")
        bias_n = p.num(t, "bias_north_m", w, 0.0, -1000, 1000) if "bias_north_m" in t else None
        bias_e = p.num(t, "bias_east_m", w, 0.0, -1000, 1000) if "bias_east_m" in t else None
        bias = p.num(t, "bias_m", w, 0.0, 0, 1000)
        if "bias_m" in t and (bias_n is not None or bias_e is not None):
            p.problems.append(f"{w}.bias_m: give bias_m or bias_north_m/bias_east_m, not both")
        walk = p.num(t, "random_walk", w, 0.0, 0, 100)
        noise = p.num(t, "noise", w, 0.0, 0, 1000)
        if k == "gps_error" and not (bias or walk or noise or bias_n or bias_e):
            p.problems.append(f"{w}: a gps_error needs bias_m, bias_north_m/bias_east_m, "
                              "random_walk or noise")
        value = p.num(t, "value", w, 0.0, 0)
        if k in ("gps_noise", "battery_drain") and "value" in t and value <= 0.0:
            p.problems.append(f"{w}.value: must be > 0")
        if k == "config_mismatch":
            value = p.num(t, "value", w, 1.25, 0.5, 2.0)
            if value == 1.0:
                p.problems.append(f"{w}.value: 1 would be the same formation")
            if at != 0.0:
                p.problems.append(f"{w}.at_s: a supervisor's configuration is what it starts "
                                  f"with: at_s must be 0, got {at:g}")
        faults.append(Fault(str(k), at, until, int(ac) if isinstance(ac, int) else None,
                            value, bias, bias_n, bias_e, walk, noise))
    north, east = p.wind(wind, "wind")
    changes = []
    raw_changes = wind.get("changes", [])
    if not isinstance(raw_changes, list):
        p.problems.append("wind.changes: must be an array of tables ([[wind.changes]])")
        raw_changes = []
    last_at = -math.inf
    for i, ch in enumerate(raw_changes):
        w = f"wind.changes[{i}]"
        t = p.keys(ch, _WIND_CHANGE, w)
        at = p.num(t, "at_s", w, None, 0.0, 36000.0)
        if at <= last_at:
            p.problems.append(f"{w}.at_s: {at:g} is not after the previous change's")
        last_at = at
        cn, ce = p.wind(t, w, required=True)
        changes.append(WindChange(at, cn, ce, p.num(t, "ramp_s", w, 10.0, 0.0, 3600.0)))
    gust_speed = p.num(wind, "gust_speed", "wind", 0.0, 0.0, 20.0)
    gust_period = p.num(wind, "gust_period_s", "wind", 5.0 if gust_speed else 0.0, 0.5, 600.0) \
        if ("gust_period_s" in wind or gust_speed) else 0.0
    if "gust_period_s" in wind and not gust_speed:
        p.problems.append("wind.gust_period_s: needs gust_speed")
    ap = p.keys(data.get("autopilot", {}), _AUTOPILOT, "autopilot")
    on_timeout = p.choice(ap, "on_timeout", "autopilot", "own_plan", ON_TIMEOUT)
    per: list[tuple[int, str]] = []
    raw_ac = ap.get("aircraft", [])
    if not isinstance(raw_ac, list):
        p.problems.append("autopilot.aircraft: must be an array of tables "
                          "([[autopilot.aircraft]])")
        raw_ac = []
    for i, a in enumerate(raw_ac):
        w = f"autopilot.aircraft[{i}]"
        t = p.keys(a, _AUTOPILOT_AC, w)
        aid = t.get("id")
        if not isinstance(aid, int) or isinstance(aid, bool):
            p.problems.append(f"{w}.id: must be an integer aircraft id, got {aid!r}")
            continue
        if aid in dict(per):
            p.problems.append(f"{w}.id: aircraft {aid} is given twice")
        per.append((aid, p.choice(t, "on_timeout", w, None, ON_TIMEOUT)))
    autopilot = AutopilotSettings(
        p.num(ap, "command_timeout_s", "autopilot", 1.0, 0.1, 60.0), on_timeout,
        p.num(ap, "loiter_radius_m", "autopilot", 150.0, 30.0, 5000.0), tuple(per))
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
    virtual = f.get("virtual_leader", False)
    if not isinstance(virtual, bool):
        p.problems.append(f"formation.virtual_leader: must be true or false, got {virtual!r}")
        virtual = False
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
        wind_ned=(north, east, p.num(wind, "down", "wind", 0.0, -5, 5)),
        turbulence=p.num(wind, "turbulence", "wind", 0.0, 0.0, 7.0),
        faults=tuple(faults), fdm=str(fdm),
        join_s=p.num(data, "join_s", "", 60.0, 0.0, 3600.0),
        leader_turn=turn,
        leader_intent=p.choice(leader, "intent", "leader", "on", ("on", "off", "lie")) or "on",
        wind_changes=tuple(changes), gust_speed=gust_speed, gust_period_s=gust_period,
        turbulence_model=p.choice(wind, "turbulence_model", "wind", "field",
                                  TURBULENCE_MODELS) or "field",
        autopilot=autopilot, virtual_leader=virtual,
        mission_file=mission_file, area_file=area_file, swath_m=swath_m,
        fleet_dir=_fleet_dir(p, data.get("fleet"), source),
        operator=_operator_events(p, data.get("operator")),
    )
    if virtual:
        for i, fl in enumerate(sc.faults):
            if fl.kind == "leader_lost" and fl.aircraft is None:
                p.problems.append(f"faults[{i}].aircraft: required with a virtual leader (it "
                                  "has no radio to silence)")
    if p.problems:
        raise ScenarioError("\n".join(f"{source}: {x}" for x in p.problems))
    return sc


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A scenario path, a fleet directory (its ``bench.toml``, as ``supervisor fleet plan``
    writes it), or the name of a shipped one (``v3`` → hil/scenarios/v3.toml)."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if p.is_dir():
        if (p / "bench.toml").is_file():
            return p / "bench.toml"
        raise ScenarioError(f"{p}: a directory but not a fleet directory (no bench.toml: "
                            "write one with supervisor fleet plan)")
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
    sc = parse_scenario(data, str(path))
    from hil.preflight import check_flyable  # the bench's checks build the formation

    check_flyable(sc)
    return sc
