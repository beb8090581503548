"""Telemetry messages built from one tick's :class:`Snapshot`: pure functions, time passed in.

What each message carries (units are MAVLink's: 1e-7 degrees, millimetres, cm/s, cdeg):

* HEARTBEAT: fixed wing, autopilot ``MAV_AUTOPILOT_GENERIC`` (the supervisor is not an
  ArduPilot or a PX4, and a GCS must not load their mode tables for it), ``custom_mode`` the
  supervisor's flight-mode code (``SUP_Status.FormationMode`` of the DBC), ``system_status``
  from the supervisor state (failsafe -> CRITICAL, fault -> EMERGENCY);
* GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD from the autopilot's last telemetry;
* SYS_STATUS with the battery and, in ``errors_count1``, the ground messages refused for
  their signature and in ``errors_comm`` the malformed ones;
* BATTERY_STATUS (QGroundControl reads the battery only from it);
* STATUSTEXT for decision changes, failsafes and refused commands, through
  :class:`TextLimiter` so that a flapping decision or a flood of refusals cannot fill the
  radio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mav

from supervisor.model import SupState

U16_MAX = 0xFFFF
#: MAVLink's STATUSTEXT carries 50 characters per message.
STATUSTEXT_LEN = 50

SYSTEM_STATUS = {
    SupState.INIT: mav.MAV_STATE_BOOT,
    SupState.STANDBY: mav.MAV_STATE_STANDBY,
    SupState.ACTIVE: mav.MAV_STATE_ACTIVE,
    SupState.FAILSAFE: mav.MAV_STATE_CRITICAL,
    SupState.AGENT_OFF: mav.MAV_STATE_STANDBY,
    SupState.FAULT: mav.MAV_STATE_EMERGENCY,
}


@dataclass(frozen=True, slots=True)
class Own:
    """The autopilot's last telemetry, in SI units and radians."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    ground_speed: float
    course: float
    vertical_speed: float
    airspeed: float
    roll: float
    pitch: float
    heading: float
    battery_percent: float
    battery_voltage: float
    armed: bool = False


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What one tick tells the ground: the supervisor's state and the aircraft's."""

    now: float
    state: SupState
    mode: str
    mode_code: int
    module: str
    reason: str
    own: Own | None
    faults: frozenset[str] = field(default_factory=frozenset)
    #: ground messages refused for a missing or bad signature, and malformed ones
    refused_signature: int = 0
    bad_messages: int = 0


def _int(value: float, lo: int, hi: int, unknown: int) -> int:
    """``value`` rounded and clamped to ``[lo, hi]``; ``unknown`` when it is not finite."""
    if not math.isfinite(value):
        return unknown
    return max(lo, min(hi, round(value)))


def boot_ms(now: float) -> int:
    """``time_boot_ms`` from the supervisor's clock (wraps at 2^32 like the field)."""
    return int(max(now, 0.0) * 1000.0) & 0xFFFFFFFF


def heartbeat(s: Snapshot) -> mav.MAVLink_heartbeat_message:
    """HEARTBEAT: fixed wing, generic autopilot, custom mode = the supervisor's mode code."""
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if s.own is not None and s.own.armed:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_GENERIC, base, s.mode_code & 0xFFFFFFFF,
        SYSTEM_STATUS.get(s.state, mav.MAV_STATE_UNINIT), 3)


def global_position_int(s: Snapshot) -> mav.MAVLink_global_position_int_message | None:
    """GLOBAL_POSITION_INT, or None before the first telemetry."""
    o = s.own
    if o is None:
        return None
    vn = o.ground_speed * math.cos(o.course)
    ve = o.ground_speed * math.sin(o.course)
    hdg = math.degrees(o.heading) % 360.0 if math.isfinite(o.heading) else math.nan
    return mav.MAVLink_global_position_int_message(
        boot_ms(s.now), _int(o.lat_deg * 1e7, -900_000_000, 900_000_000, 0),
        _int(o.lon_deg * 1e7, -1_800_000_000, 1_800_000_000, 0),
        _int(o.alt_m * 1000.0, -2**31, 2**31 - 1, 0),
        _int(o.relative_alt_m * 1000.0, -2**31, 2**31 - 1, 0),
        _int(vn * 100.0, -32768, 32767, 0), _int(ve * 100.0, -32768, 32767, 0),
        _int(-o.vertical_speed * 100.0, -32768, 32767, 0),
        _int(hdg * 100.0, 0, 35999, U16_MAX))


def attitude(s: Snapshot) -> mav.MAVLink_attitude_message | None:
    """ATTITUDE (rates unknown: 0), or None before the first telemetry."""
    o = s.own
    if o is None or not all(math.isfinite(v) for v in (o.roll, o.pitch, o.heading)):
        return None
    yaw = math.atan2(math.sin(o.heading), math.cos(o.heading))
    return mav.MAVLink_attitude_message(boot_ms(s.now), o.roll, o.pitch, yaw, 0.0, 0.0, 0.0)


def vfr_hud(s: Snapshot) -> mav.MAVLink_vfr_hud_message | None:
    """VFR_HUD (throttle unknown: 0), or None before the first telemetry."""
    o = s.own
    if o is None:
        return None
    hdg = _int(math.degrees(o.heading) % 360.0 if math.isfinite(o.heading) else math.nan,
               0, 359, 0)
    def f(v: float) -> float:
        return v if math.isfinite(v) else 0.0
    return mav.MAVLink_vfr_hud_message(f(o.airspeed), f(o.ground_speed), hdg, 0, f(o.alt_m),
                                       f(o.vertical_speed))


def _battery(s: Snapshot) -> tuple[int, int]:
    """(voltage mV or UINT16_MAX, remaining % or -1)."""
    if s.own is None:
        return U16_MAX, -1
    mv = _int(s.own.battery_voltage * 1000.0, 0, U16_MAX - 1, U16_MAX)
    pct = s.own.battery_percent
    return mv, (_int(pct, 0, 100, -1) if pct >= 0 else -1)


def sys_status(s: Snapshot) -> mav.MAVLink_sys_status_message:
    """SYS_STATUS: battery, malformed ground messages (``errors_comm``), refused signatures
    (``errors_count1``)."""
    mv, pct = _battery(s)
    return mav.MAVLink_sys_status_message(
        0, 0, 0, 0, mv, -1, pct, 0, min(s.bad_messages, U16_MAX),
        min(s.refused_signature, U16_MAX), 0, 0, 0)


def battery_status(s: Snapshot) -> mav.MAVLink_battery_status_message:
    """BATTERY_STATUS: total voltage in cell 0 (cells unknown), remaining %."""
    mv, pct = _battery(s)
    cells = [mv] + [U16_MAX] * 9
    return mav.MAVLink_battery_status_message(
        0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_UNKNOWN, 0x7FFF, cells, -1, -1,
        -1, pct)


def statustext(severity: int, text: str) -> mav.MAVLink_statustext_message:
    """STATUSTEXT of at most 50 characters (longer text is cut, marked with ``~``)."""
    data = text.encode("ascii", "replace")
    if len(data) > STATUSTEXT_LEN:
        data = data[:STATUSTEXT_LEN - 1] + b"~"
    return mav.MAVLink_statustext_message(severity, data)


#: Chunks one long STATUSTEXT may take at most (MAVLink 2 ``id``/``chunk_seq``: 200
#: characters; more is cut, marked with ``~``).
MAX_CHUNKS = 4


def statustext_chunks(severity: int, text: str,
                      text_id: int) -> list[mav.MAVLink_statustext_message]:
    """``text`` as one STATUSTEXT when it fits in 50 characters, else as MAVLink 2 chunks
    of one ``text_id`` (1-65535) that QGroundControl and MAVProxy put back together: each
    full, the last shorter (an empty one after a text of a multiple of 50 characters)."""
    data = text.encode("ascii", "replace")
    if len(data) <= STATUSTEXT_LEN:
        return [mav.MAVLink_statustext_message(severity, data)]
    limit = STATUSTEXT_LEN * MAX_CHUNKS - 1  # the last chunk must be short: it ends the text
    if len(data) > limit:
        data = data[:limit - 1] + b"~"
    parts = [data[i:i + STATUSTEXT_LEN] for i in range(0, len(data), STATUSTEXT_LEN)]
    if len(parts[-1]) == STATUSTEXT_LEN:
        parts.append(b"")
    tid = (text_id - 1) % 0xFFFF + 1
    return [mav.MAVLink_statustext_message(severity, part, tid, seq)
            for seq, part in enumerate(parts)]


def changes(prev: Snapshot | None, cur: Snapshot) -> list[tuple[int, str]]:
    """STATUSTEXT lines (severity, text) for what changed since ``prev``: the state or mode,
    faults raised or cleared. Nothing on the first snapshot but the state it starts in."""
    out: list[tuple[int, str]] = []
    if prev is None or (prev.state, prev.mode, prev.module) != (cur.state, cur.mode,
                                                                 cur.module):
        sev = (mav.MAV_SEVERITY_WARNING if cur.state in (SupState.FAILSAFE, SupState.FAULT)
               else mav.MAV_SEVERITY_INFO)
        text = f"{cur.state.name.lower()} {cur.mode}/{cur.module}"
        if cur.reason:
            text += f": {cur.reason}"
        out.append((sev, text))
    if prev is not None:
        raised = sorted(cur.faults - prev.faults)
        cleared = sorted(prev.faults - cur.faults)
        if raised:
            out.append((mav.MAV_SEVERITY_WARNING, "fault " + ",".join(raised)))
        if cleared:
            out.append((mav.MAV_SEVERITY_INFO, "cleared " + ",".join(cleared)))
    return out


class TextLimiter:
    """A token bucket for STATUSTEXT: ``per_s`` a second, bursts of ``2 * per_s``; what does
    not fit is dropped and counted (``dropped``), never queued to go out late."""

    def __init__(self, per_s: float) -> None:
        if not (math.isfinite(per_s) and per_s > 0):
            raise ValueError(f"STATUSTEXT rate must be > 0 per second, not {per_s!r}")
        self.per_s = per_s
        self.burst = max(1.0, 2.0 * per_s)
        self._tokens = self.burst
        self._t: float | None = None
        self.dropped = 0

    def allow(self, now: float) -> bool:
        """Whether one more STATUSTEXT may go at ``now``."""
        if self._t is not None and now > self._t:
            self._tokens = min(self.burst, self._tokens + (now - self._t) * self.per_s)
        self._t = now if self._t is None else max(self._t, now)
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        self.dropped += 1
        return False
