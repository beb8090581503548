"""The supervisor's settings as the ground station sees them: which may change in flight.

Each :class:`Setting` is a MAVLink parameter (at most 16 characters) mirroring one config
key. Writable are thresholds that only the rules read each tick (so a new value takes effect
on the next tick and nothing else holds an old copy), the failsafe loiter radius and the
``predictive`` formation controller's guidance gains (the controller reads its parameters on
every update). A value set is checked exactly as the config file checks it: the key's range
from :mod:`supervisor.config`, the cross-checks of ``[timeouts]``
(:func:`supervisor.config.timeout_problems`), and the controller's own parameter class
(:func:`supervisor.formation.base.build_params`). Read-only are what the rest of the
supervisor was built from: the aircraft's identity, the loop rate, the airframe limits, and
``leader_stale_s`` / ``leader_lost_s`` (the formation controller holds them too: one notion
of stale and lost for both). Pure functions over a :class:`Config` and the controller's
parameters; the supervisor applies the result.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from supervisor.config import (
    LOITER_RADIUS_RANGE_M,
    LOW_BATTERY_RANGE,
    TIMEOUT_RANGE_S,
    Config,
    timeout_problems,
)
from supervisor.errors import ConfigError
from supervisor.formation.base import build_params


@dataclass(frozen=True, slots=True)
class Setting:
    """One parameter: its MAVLink name, the config key it mirrors, its range."""

    name: str
    key: str
    lo: float
    hi: float
    writable: bool
    integer: bool = False


_T = TIMEOUT_RANGE_S
#: The predictive controller's gains settable in flight: MAVLink name -> parameter.
GAINS = {
    "FM_LOOKAHEAD": "lookahead_s",
    "FM_XTRACK_K": "xtrack_gain",
    "FM_SPEED_K": "speed_gain",
    "FM_JOIN_DIST": "join_distance",
    "FM_MAINT_TOL": "maintain_tolerance",
}
SETTINGS: tuple[Setting, ...] = (
    Setting("SUP_AIRCRAFT_ID", "aircraft.id", 0, 15, False, integer=True),
    Setting("SUP_LOOP_HZ", "loop.rate_hz", 1, 100, False),
    Setting("LIM_MIN_SPD", "limits.min_speed", 5, 100, False),
    Setting("LIM_CRUISE_SPD", "limits.cruise_speed", 5, 100, False),
    Setting("LIM_MAX_SPD", "limits.max_speed", 5, 100, False),
    Setting("LIM_MAX_BANK", "limits.max_bank_deg", 5, 60, False),
    Setting("TO_TELEM_STALE", "timeouts.telemetry_stale_s", *_T, True),
    Setting("TO_LDR_STALE", "timeouts.leader_stale_s", *_T, False),
    Setting("TO_LDR_HOLD", "timeouts.leader_hold_s", *_T, True),
    Setting("TO_LOITER", "timeouts.loiter_s", *_T, True),
    Setting("TO_LDR_LOST", "timeouts.leader_lost_s", *_T, False),
    Setting("TO_SUCC_GRACE", "timeouts.succession_grace_s", *_T, True),
    Setting("TO_REJOIN", "timeouts.rejoin_confirm_s", *_T, True),
    Setting("BATT_LOW_PCT", "battery.low_percent", *LOW_BATTERY_RANGE, True),
    # 0: the mission's loiter radius (the key left out of the config)
    Setting("FS_LOIT_RAD", "failsafe.loiter_radius_m", 0.0, LOITER_RADIUS_RANGE_M[1], True),
)
GAIN_SETTINGS = tuple(Setting(name, f"formation.params.{field}", 0.0, math.inf, True)
                      for name, field in GAINS.items())


def settings_for(config: Config) -> tuple[Setting, ...]:
    """The parameters of a supervisor with ``config`` (the gains only for ``predictive``)."""
    return SETTINGS + (GAIN_SETTINGS if config.algorithm == "predictive" else ())


def value_of(setting: Setting, config: Config, gains: Any) -> float:
    """The value ``setting`` has now (``gains``: the controller's parameter dataclass)."""
    section, _, key = setting.key.partition(".")
    if section == "aircraft":
        return float(config.aircraft_id)
    if section == "loop":
        return config.loop_hz
    if section == "limits":
        if key == "max_bank_deg":
            return math.degrees(config.limits.max_bank)
        return float(getattr(config.limits, key))
    if section == "timeouts":
        return float(getattr(config.timeouts, key))
    if section == "battery":
        return config.low_battery_percent
    if section == "failsafe":
        return config.failsafe.loiter_radius_m or 0.0
    return float(getattr(gains, key.removeprefix("params.")))


def with_value(setting: Setting, value: float, config: Config,
               gains: Any) -> tuple[Config, Any] | str:
    """The config and controller parameters with ``setting`` at ``value``, or why not (one
    line naming the config key, as the config file's check says it)."""
    section, _, key = setting.key.partition(".")
    if not setting.writable:
        return f"{setting.name} ({setting.key}) is read-only in flight"
    if not math.isfinite(value):
        return f"{setting.name}: {value!r} is not a number"
    if section == "timeouts":
        lo, hi = TIMEOUT_RANGE_S
        if not lo <= value <= hi:
            return f"{setting.key}: {value:g} is not in [{lo:g}, {hi:g}]"
        t = dataclasses.replace(config.timeouts, **{key: value})
        problems = timeout_problems(t, config.own_state_hz)
        if problems:
            return problems[0]
        return dataclasses.replace(config, timeouts=t), gains
    if section == "battery":
        lo, hi = LOW_BATTERY_RANGE
        if not lo <= value <= hi:
            return f"{setting.key}: {value:g} is not in [{lo:g}, {hi:g}]"
        return dataclasses.replace(config, low_battery_percent=value), gains
    if section == "failsafe":
        lo, hi = LOITER_RADIUS_RANGE_M
        if value != 0.0 and not lo <= value <= hi:
            return f"{setting.key}: {value:g} is not in [{lo:g}, {hi:g}] (0: the mission's)"
        fs = dataclasses.replace(config.failsafe, loiter_radius_m=value or None)
        return dataclasses.replace(config, failsafe=fs), gains
    field = key.removeprefix("params.")
    current = {f.name: getattr(gains, f.name) for f in dataclasses.fields(gains)}
    try:
        new = build_params(type(gains), {**current, field: value}, "formation.params")
    except ConfigError as exc:
        return str(exc)
    return config, new
