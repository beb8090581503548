"""The supervisor's TOML configuration, checked field by field.

Every field is validated with a message that names it (``can.channel: ...``); unknown
sections and keys are errors (strict by default, so a misspelt key is not silently ignored).
All problems are collected and reported together, one per line. Relative paths are resolved
against the config file's directory. Feet and knots never appear here: SI units and degrees
for angles given by people (converted to radians on load).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from supervisor.errors import ConfigError, os_error_text
from supervisor.gcs.settings import DEFAULT_RATES, GcsSettings, check_url
from supervisor.io.bus import KNOWN_INTERFACES, BusConfig
from supervisor.model import AircraftLimits
from supervisor.timeouts import LOW_BATTERY_PERCENT, Timeouts

__all__ = ["Config", "ConfigProblems", "Timeouts", "load_config", "parse_config"]

FORMATION_ALGORITHMS = ("predictive", "thesis")
#: Every ``[timeouts]`` value is in this range (s).
TIMEOUT_RANGE_S = (0.05, 3600.0)
#: ``[battery] low_percent``.
LOW_BATTERY_RANGE = (0.0, 100.0)
#: ``[failsafe] loiter_radius_m``.
LOITER_RADIUS_RANGE_M = (20.0, 5000.0)


class ConfigProblems(ConfigError):
    """Several problems in one config file (or the files it names); ``problems`` holds one
    line each, prefixed with ``source`` when given (else each line names its own file)."""

    def __init__(self, source: str | None, problems: list[str]) -> None:
        self.problems = [f"{source}: {p}" if source is not None else p for p in problems]
        super().__init__("\n".join(self.problems))


@dataclass(frozen=True, slots=True)
class Failsafe:
    """How this aircraft flies its failsafe loiter and return home (``[failsafe]``).

    ``None`` leaves the value to the mission (``[loiter] radius``/``direction``), else the
    defaults: radius ``DEFAULT_LOITER_RADIUS_M``, clockwise, and the altitude flown when the
    failsafe began. ``altitude_m`` (AMSL) is per aircraft, so a fleet can loiter stacked.
    ``loiter_direction`` is +1 clockwise, -1 counter-clockwise.
    """

    loiter_radius_m: float | None = None
    loiter_direction: int | None = None
    altitude_m: float | None = None


@dataclass(frozen=True, slots=True)
class Config:
    """A validated supervisor configuration."""

    source: Path
    name: str
    aircraft_id: int
    can: BusConfig
    dbc: Path | None
    formation_file: Path | None
    formation_drone: str
    algorithm: str
    rules_dir: Path | None
    mission_file: Path | None
    loop_hz: float
    heartbeat_hz: float
    own_state_hz: float
    limits: AircraftLimits
    timeouts: Timeouts
    low_battery_percent: float
    home: tuple[float, float, float] | None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    failsafe: Failsafe = field(default_factory=Failsafe)
    #: where the home taken from the first GPS fix is kept across restarts (``[state] dir``,
    #: default: systemd's ``$STATE_DIRECTORY`` as passed to ``load_config``)
    state_dir: Path | None = None
    #: the MAVLink ground link (``[gcs]``, off by default)
    gcs: GcsSettings = field(default_factory=GcsSettings)
    #: the time constant (s) the own position follows the autopilot's fixes with, smoothed
    #: with its velocity (``[state] position_tau_s``, ``supervisor.posfilter``; 0: raw fixes)
    position_tau_s: float = 1.0


_SCHEMA: dict[str, dict[str, tuple[type | tuple[type, ...], bool]]] = {
    # section -> key -> (types, required)
    "aircraft": {"name": (str, True), "id": (int, True), "home": (list, False)},
    "can": {"interface": (str, False), "channel": (str, False), "bitrate": (int, False),
            "dbc": (str, False), "kernel_filters": (bool, False),
            "tx_timeout_s": ((int, float), False),
            "options": (dict, False)},
    "formation": {"file": (str, False), "drone": (str, False), "algorithm": (str, False),
                  "params": (dict, False)},
    "rules": {"dir": (str, False)},
    "mission": {"file": (str, False)},
    "loop": {"rate_hz": ((int, float), False), "heartbeat_hz": ((int, float), False),
             "own_state_hz": ((int, float), False)},
    "limits": {"min_speed": ((int, float), False), "cruise_speed": ((int, float), False),
               "max_speed": ((int, float), False), "max_bank_deg": ((int, float), False),
               "max_climb_rate": ((int, float), False), "max_sink_rate": ((int, float), False)},
    "timeouts": {k: ((int, float), False) for k in Timeouts.__dataclass_fields__},
    "battery": {"low_percent": ((int, float), False)},
    "avoidance": {"params": (dict, False)},
    "failsafe": {"loiter_radius_m": ((int, float), False), "loiter_direction": (str, False),
                 "altitude_m": ((int, float), False)},
    "state": {"dir": (str, False), "position_tau_s": ((int, float), False)},
    "gcs": {"enabled": (bool, False), "url": (str, False), "system_id": (int, False),
            "key_file": (str, False), "rates": (dict, False),
            "max_messages_per_tick": (int, False), "max_commands_per_tick": (int, False),
            "statustext_per_s": ((int, float), False)},
}


def _type_name(t: type | tuple[type, ...]) -> str:
    names = {int: "an integer", float: "a number", str: "a string", bool: "true/false",
             list: "a list", dict: "a table"}
    if isinstance(t, tuple):
        return "a number" if set(t) == {int, float} else " or ".join(names[x] for x in t)
    return names[t]


class _Reader:
    def __init__(self, data: dict[str, Any], base: Path) -> None:
        self.data = data
        self.base = base
        self.problems: list[str] = []

    def check_shape(self) -> None:
        for section, body in self.data.items():
            if section not in _SCHEMA:
                self.problems.append(f"unknown section [{section}] (known: {', '.join(_SCHEMA)})")
                continue
            if not isinstance(body, dict):
                self.problems.append(f"{section}: must be a table")
                continue
            for key, value in body.items():
                spec = _SCHEMA[section].get(key)
                if spec is None:
                    self.problems.append(f"{section}.{key}: unknown key")
                    continue
                types = spec[0] if isinstance(spec[0], tuple) else (spec[0],)
                if isinstance(value, bool) and bool not in types:
                    self.problems.append(f"{section}.{key}: must be {_type_name(spec[0])}")
                elif not isinstance(value, types):
                    self.problems.append(f"{section}.{key}: must be {_type_name(spec[0])}, "
                                         f"got {value!r}")
        for section, keys in _SCHEMA.items():
            for key, (_, required) in keys.items():
                body = self.data.get(section, {})
                if required and isinstance(body, dict) and key not in body:
                    self.problems.append(f"{section}.{key}: required")

    def get(self, section: str, key: str, default: Any) -> Any:
        body = self.data.get(section)
        if not isinstance(body, dict):
            return default
        value = body.get(key, default)
        spec = _SCHEMA[section][key][0]
        types = spec if isinstance(spec, tuple) else (spec,)
        if isinstance(value, bool) and bool not in types:
            return default
        return value if isinstance(value, types) else default

    def number(self, section: str, key: str, default: float, lo: float, hi: float) -> float:
        value = float(self.get(section, key, default))
        if not (math.isfinite(value) and lo <= value <= hi):
            self.problems.append(f"{section}.{key}: {value:g} is not in [{lo:g}, {hi:g}]")
            return default
        return value

    def path(self, section: str, key: str, *, must_be_dir: bool = False) -> Path | None:
        raw = self.get(section, key, None)
        if raw is None or raw == "":
            return None
        p = Path(raw)
        p = p if p.is_absolute() else (self.base / p)
        if must_be_dir and not p.is_dir():
            self.problems.append(f"{section}.{key}: directory {p} does not exist")
        elif not must_be_dir and not p.is_file():
            self.problems.append(f"{section}.{key}: file {p} does not exist")
        return p


def timeout_problems(t: Timeouts, own_state_hz: float) -> list[str]:
    """What is wrong with ``[timeouts]`` as a whole (each value is in ``TIMEOUT_RANGE_S``
    already): the config file's checks, and those of a timeout set in flight."""
    out = []
    if not t.leader_stale_s < t.leader_lost_s:
        out.append("timeouts: leader_stale_s must be below leader_lost_s")
    if not t.succession_grace_s > 2.0 / own_state_hz:
        out.append(f"timeouts.succession_grace_s: {t.succession_grace_s:g} must "
                   f"exceed two radio broadcast periods ({2.0 / own_state_hz:g} s at "
                   f"loop.own_state_hz {own_state_hz:g}): the first successor must be "
                   "heard before the second acts")
    if not t.rejoin_confirm_s < t.leader_lost_s:
        out.append("timeouts: rejoin_confirm_s must be below leader_lost_s")
    return out


def _failsafe(r: _Reader) -> Failsafe:
    radius = alt = direction = None
    if r.get("failsafe", "loiter_radius_m", None) is not None:
        radius = r.number("failsafe", "loiter_radius_m", 80.0, *LOITER_RADIUS_RANGE_M)
    raw = r.get("failsafe", "loiter_direction", None)
    if raw is not None:
        direction = {"cw": 1, "ccw": -1}.get(raw)
        if direction is None:
            r.problems.append(f'failsafe.loiter_direction: must be "cw" or "ccw", not {raw!r}')
    if r.get("failsafe", "altitude_m", None) is not None:
        alt = r.number("failsafe", "altitude_m", 0.0, -500.0, 12_000.0)
    return Failsafe(radius, direction, alt)


def _gcs(r: _Reader, aircraft_id: int, loop_hz: float) -> GcsSettings:
    """``[gcs]``: the ground link's address, MAVLink system id, key file and rates."""
    d = GcsSettings()
    url = r.get("gcs", "url", d.url)
    problem = check_url(url)
    if problem is not None:
        r.problems.append(f"gcs.url: {problem}")
    system_id = r.get("gcs", "system_id", aircraft_id + 1)
    if not 1 <= system_id <= 254:
        r.problems.append(f"gcs.system_id: {system_id} is not in [1, 254] (0 is every system, "
                          "255 the ground station's)")
    rates = dict(DEFAULT_RATES)
    for name, value in r.get("gcs", "rates", {}).items():
        if name not in DEFAULT_RATES:
            r.problems.append(f"gcs.rates.{name}: unknown message (known: "
                              f"{', '.join(DEFAULT_RATES)})")
        elif isinstance(value, bool) or not isinstance(value, int | float) \
                or not (math.isfinite(value) and 0.0 <= value <= loop_hz):
            r.problems.append(f"gcs.rates.{name}: {value!r} is not a rate in [0, {loop_hz:g}] "
                              "Hz (loop.rate_hz; 0 switches it off)")
        else:
            rates[name] = float(value)
    max_messages = r.get("gcs", "max_messages_per_tick", d.max_messages_per_tick)
    if not 1 <= max_messages <= 1000:
        r.problems.append(f"gcs.max_messages_per_tick: {max_messages} is not in [1, 1000]")
    max_commands = r.get("gcs", "max_commands_per_tick", d.max_commands_per_tick)
    if not 1 <= max_commands <= 100:
        r.problems.append(f"gcs.max_commands_per_tick: {max_commands} is not in [1, 100]")
    return GcsSettings(
        enabled=r.get("gcs", "enabled", False), url=url, system_id=system_id,
        key_file=r.path("gcs", "key_file"), rates=rates, max_messages_per_tick=max_messages,
        max_commands_per_tick=max_commands,
        statustext_per_s=r.number("gcs", "statustext_per_s", d.statustext_per_s, 0.1, 20.0),
        max_rate_hz=loop_hz)


def parse_config(data: dict[str, Any], source: Path, *,
                 state_directory: str | None = None) -> Config:
    """Validate parsed TOML ``data`` read from ``source``. ``state_directory`` is the state
    directory when the config names none (``supervisor run`` passes systemd's
    ``$STATE_DIRECTORY``)."""
    r = _Reader(data, source.parent)
    r.check_shape()
    name = r.get("aircraft", "name", "")
    if "aircraft" in data and isinstance(name, str) and not name.strip():
        r.problems.append("aircraft.name: must not be empty")
    aircraft_id = r.get("aircraft", "id", 0)
    if not 0 <= aircraft_id <= 15:
        r.problems.append(f"aircraft.id: {aircraft_id} is not in [0, 15] (the contract carries "
                          "16 peers)")
    home = None
    raw_home = r.get("aircraft", "home", None)
    if raw_home is not None:
        if (len(raw_home) != 3 or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                          for v in raw_home)):
            r.problems.append("aircraft.home: must be [latitude_deg, longitude_deg, altitude_m]")
        elif not (-90 <= raw_home[0] <= 90 and -180 <= raw_home[1] <= 180
                  and all(math.isfinite(v) for v in raw_home)):
            r.problems.append(f"aircraft.home: {raw_home} is not a valid position")
        else:
            home = (float(raw_home[0]), float(raw_home[1]), float(raw_home[2]))
    interface = r.get("can", "interface", "socketcan")
    if not interface:
        r.problems.append("can.interface: must not be empty")
    elif interface not in KNOWN_INTERFACES:
        import can  # python-can knows the full list of backends

        if interface not in can.interfaces.VALID_INTERFACES:
            r.problems.append(f"can.interface: unknown python-can interface {interface!r} "
                              f"(e.g. {', '.join(KNOWN_INTERFACES)})")
    channel = r.get("can", "channel", "can0")
    if not channel:
        r.problems.append("can.channel: must not be empty")
    bitrate = r.get("can", "bitrate", 500_000)
    if bitrate not in (10_000, 20_000, 50_000, 100_000, 125_000, 250_000, 500_000, 800_000,
                       1_000_000):
        r.problems.append(f"can.bitrate: {bitrate} is not a standard CAN bitrate")
    bus = BusConfig(
        interface=interface, channel=channel, bitrate=bitrate,
        tx_timeout_s=r.number("can", "tx_timeout_s", 0.005, 0.0, 1.0),
        kernel_filters=r.get("can", "kernel_filters", True),
        options=r.get("can", "options", {}),
    )
    algorithm = r.get("formation", "algorithm", "predictive")
    if algorithm not in FORMATION_ALGORITHMS:
        r.problems.append(f"formation.algorithm: {algorithm!r} is not one of "
                          f"{', '.join(FORMATION_ALGORITHMS)}")
    loop_hz = r.number("loop", "rate_hz", 10.0, 1.0, 100.0)
    heartbeat_hz = r.number("loop", "heartbeat_hz", 2.0, 0.2, 20.0)
    own_state_hz = r.number("loop", "own_state_hz", 10.0, 0.5, 50.0)
    if heartbeat_hz > loop_hz:
        r.problems.append(f"loop.heartbeat_hz: {heartbeat_hz:g} is above loop.rate_hz {loop_hz:g}")
    if own_state_hz > loop_hz:
        r.problems.append(f"loop.own_state_hz: {own_state_hz:g} is above loop.rate_hz "
                          f"{loop_hz:g}")
    d = AircraftLimits()
    limits = AircraftLimits(
        min_speed=r.number("limits", "min_speed", d.min_speed, 5.0, 100.0),
        cruise_speed=r.number("limits", "cruise_speed", d.cruise_speed, 5.0, 100.0),
        max_speed=r.number("limits", "max_speed", d.max_speed, 5.0, 100.0),
        max_bank=math.radians(r.number("limits", "max_bank_deg", math.degrees(d.max_bank), 5.0,
                                       60.0)),
        max_climb_rate=r.number("limits", "max_climb_rate", d.max_climb_rate, 0.1, 20.0),
        max_sink_rate=r.number("limits", "max_sink_rate", d.max_sink_rate, 0.1, 20.0),
    )
    if not limits.min_speed < limits.cruise_speed < limits.max_speed:
        r.problems.append("limits: need min_speed < cruise_speed < max_speed, got "
                          f"{limits.min_speed:g}, {limits.cruise_speed:g}, {limits.max_speed:g}")
    t = Timeouts()
    timeouts = Timeouts(**{
        k: r.number("timeouts", k, getattr(t, k), *TIMEOUT_RANGE_S)
        for k in Timeouts.__dataclass_fields__
    })
    r.problems.extend(timeout_problems(timeouts, own_state_hz))
    formation_file = r.path("formation", "file")
    rules_dir = r.path("rules", "dir", must_be_dir=True)
    mission_file = r.path("mission", "file")
    dbc = r.path("can", "dbc")
    failsafe = _failsafe(r)
    gcs = _gcs(r, aircraft_id if isinstance(aircraft_id, int) else 0, loop_hz)
    state_dir = r.path("state", "dir", must_be_dir=True)
    position_tau_s = r.number("state", "position_tau_s", 1.0, 0.0, 10.0)
    if state_dir is None and state_directory:
        state_dir = Path(state_directory)
        if not state_dir.is_dir():
            r.problems.append(f"state directory {state_dir} ($STATE_DIRECTORY) does not exist")
    if r.problems:
        raise ConfigProblems(str(source), r.problems)
    return Config(
        source=source, name=name, aircraft_id=aircraft_id, can=bus, dbc=dbc,
        formation_file=formation_file, formation_drone=r.get("formation", "drone", name),
        algorithm=algorithm, rules_dir=rules_dir, mission_file=mission_file, loop_hz=loop_hz,
        heartbeat_hz=heartbeat_hz, own_state_hz=own_state_hz, limits=limits, timeouts=timeouts,
        low_battery_percent=r.number("battery", "low_percent", LOW_BATTERY_PERCENT,
                                     *LOW_BATTERY_RANGE), home=home,
        params={"formation": r.get("formation", "params", {}),
                "avoidance": r.get("avoidance", "params", {})},
        failsafe=failsafe, state_dir=state_dir, gcs=gcs, position_tau_s=position_tau_s,
    )


def load_config(path: str | Path, *, state_directory: str | None = None) -> Config:
    """Read and validate the config file at ``path`` (``state_directory``: see
    :func:`parse_config`)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ConfigError("config file not found", str(p)) from exc
    except OSError as exc:
        raise ConfigError(f"cannot read config file: {os_error_text(exc)}", str(p)) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read config file: {exc}", str(p)) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"TOML syntax error: {exc}", str(p)) from exc
    return parse_config(data, p, state_directory=state_directory)
