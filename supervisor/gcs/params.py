"""MAVLink parameters: the ground link's telemetry rates (settable in flight, each in
``[0, loop.rate_hz]`` like ``[gcs] rates``) and read-only identities, and the supervisor's
settings (:mod:`supervisor.inflight`, through :class:`SettingsHost`: a value in range is
then checked and applied by the supervisor, which may still refuse it).

A parameter set that is out of range, not finite, unknown or read-only is refused with the
reason, and answered (as the parameter protocol says) with PARAM_VALUE of the value that
stays. Pure bookkeeping: the station sends the messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import common as mav

from supervisor.inflight import Setting

#: Parameter name -> telemetry rate key (``GcsSettings.rates``).
RATE_PARAMS = {
    "GCS_RATE_HB": "heartbeat",
    "GCS_RATE_POS": "global_position_int",
    "GCS_RATE_ATT": "attitude",
    "GCS_RATE_HUD": "vfr_hud",
    "GCS_RATE_SYS": "sys_status",
    "GCS_RATE_BAT": "battery_status",
}


@dataclass(frozen=True, slots=True)
class Param:
    """One parameter: its value, range and whether the ground may set it."""

    name: str
    value: float
    lo: float
    hi: float
    writable: bool
    integer: bool = False


class SettingsHost(Protocol):
    """The supervisor's settings, to read and to set (:mod:`supervisor.inflight`)."""

    def settings(self) -> list[tuple[Setting, float]]:
        """Every setting with its value now."""

    def set_setting(self, name: str, value: float) -> str | None:
        """Set ``name`` to ``value``; why not, or None once set."""


def host_params(host: SettingsHost) -> list[Param]:
    """The parameters of ``host``'s settings."""
    return [Param(s.name, v, s.lo, s.hi, s.writable, s.integer) for s, v in host.settings()]


class ParamTable:
    """The parameters in a fixed order (their MAVLink index)."""

    def __init__(self, params: list[Param]) -> None:
        for p in params:
            if len(p.name) > 16:
                raise ValueError(f"parameter name {p.name!r} is longer than 16 characters")
        self._params = {p.name: p for p in params}
        self._order = [p.name for p in params]

    def extend(self, params: list[Param]) -> None:
        """Add ``params`` at the end (their indexes follow the ones there)."""
        for p in params:
            if len(p.name) > 16 or p.name in self._params:
                raise ValueError(f"parameter name {p.name!r} is too long or taken")
            self._params[p.name] = p
            self._order.append(p.name)

    def restore(self, param: Param) -> None:
        """Put ``param`` back as it was (a set the supervisor refused after the range
        check)."""
        self._params[param.name] = param

    def __len__(self) -> int:
        return len(self._order)

    def names(self) -> list[str]:
        """The names in index order."""
        return list(self._order)

    def get(self, name: str) -> Param | None:
        """The parameter called ``name`` (None: no such parameter)."""
        return self._params.get(name)

    def by_index(self, index: int) -> Param | None:
        """The parameter at MAVLink index ``index`` (None: out of range)."""
        return self._params[self._order[index]] if 0 <= index < len(self._order) else None

    def value_msg(self, name: str) -> mav.MAVLink_param_value_message:
        """PARAM_VALUE for parameter ``name``."""
        p = self._params[name]
        kind = mav.MAV_PARAM_TYPE_INT32 if p.integer else mav.MAV_PARAM_TYPE_REAL32
        return mav.MAVLink_param_value_message(p.name.encode("ascii"), float(p.value), kind,
                                               len(self._order), self._order.index(name))

    def set(self, name: str, value: float) -> str | None:
        """Set ``name`` to ``value``; the reason it is refused, or None once set."""
        p = self._params.get(name)
        if p is None:
            return f"no parameter {name!r}"
        if not p.writable:
            return f"{name} is read-only"
        if not (math.isfinite(value) and p.lo <= value <= p.hi):
            return f"{name} {value:g} not in [{p.lo:g}, {p.hi:g}]"
        if p.integer and value != math.floor(value):
            return f"{name} {value:g} is not a whole number"
        self._params[name] = Param(p.name, float(value), p.lo, p.hi, p.writable, p.integer)
        return None


def param_name(raw: object) -> str:
    """A PARAM_* message's ``param_id`` as text (pymavlink gives str or bytes, NUL-padded;
    hostile bytes become replacement characters, never an exception)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]
