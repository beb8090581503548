"""The ground station as the supervisor sees it: serviced twice per tick with the tick's time.

``receive(now)`` (before the rules) reads the link, answers what needs answering and returns
the operator commands for the rules; ``publish(snapshot)`` (after them) sends the telemetry
that is due and the STATUSTEXT lines. Neither blocks: see :mod:`supervisor.gcs.link`.

Security: with a signing key, a command (COMMAND_LONG, COMMAND_INT) that is unsigned, wrongly
signed or replayed (a signature timestamp not after the last one of its stream: pymavlink
checks it) is refused: ``COMMAND_ACK`` DENIED, a rate-limited STATUSTEXT and log line, and
the ``unsigned`` / ``bad_signature`` counters, whose sum goes out in SYS_STATUS.
Telemetry, the station's heartbeats and what only reads (PARAM_REQUEST_LIST,
PARAM_REQUEST_READ, MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION) may come unsigned, so a
ground station without the key can watch; PARAM_SET needs the signature as commands do.
The mission protocol (:mod:`supervisor.gcs.mission_protocol`) likewise: downloads may come
unsigned, an upload (MISSION_COUNT, the items), MISSION_CLEAR_ALL and MISSION_SET_CURRENT
need the signature (an unsigned MISSION_COUNT is answered MISSION_ACK DENIED).
Without a key commands are accepted unsigned (a warning at start). Hostile input (malformed
bytes, unknown messages, a flood of commands) is counted and logged at most once per 10 s
per kind.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mav

from supervisor import __version__
from supervisor.gcs import telemetry as tm
from supervisor.gcs.commands import (
    CMD_LOITER,
    LoiterPlan,
    LoiterShape,
    Mapped,
    command_ack,
    map_command,
    map_loiter_message,
    map_mode,
)
from supervisor.gcs.link import GcsLink
from supervisor.gcs.mission_protocol import READS as MISSION_READS
from supervisor.gcs.mission_protocol import WRITES as MISSION_WRITES
from supervisor.gcs.mission_protocol import MissionProtocol, RouteHost
from supervisor.gcs.params import (
    RATE_PARAMS,
    Param,
    ParamTable,
    SettingsHost,
    host_params,
    param_name,
)
from supervisor.gcs.settings import GcsSettings
from supervisor.logs import RateLimitedLogger
from supervisor.periodic import Periodic
from supervisor.rules.facts import GCS_SEQ_BASE, OperatorCommand

log = logging.getLogger("supervisor.gcs")

#: Messages that act on the aircraft, so need a signature when a key is configured.
PROTECTED = frozenset({"COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "SET_MODE",
                       "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                       "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"})
#: What only reads: answered without a signature.
READ_ONLY = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ"}) | MISSION_READS
READ_ONLY_COMMANDS = frozenset({mav.MAV_CMD_REQUEST_MESSAGE,
                                mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                                mav.MAV_CMD_GET_HOME_POSITION})
#: What AUTOPILOT_VERSION says the supervisor speaks: MISSION_INT makes QGroundControl use
#: MISSION_ITEM_INT; COMMAND_INT; the fence and rally mission protocols (upload and
#: download: :mod:`supervisor.gcs.mission_protocol`).
CAPABILITIES = (mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
#: Telemetry builders by rate key (``GcsSettings.rates``), sent in this order.
BUILDERS: dict[str, Callable[[tm.Snapshot], Any]] = {
    "heartbeat": tm.heartbeat,
    "global_position_int": tm.global_position_int,
    "attitude": tm.attitude,
    "vfr_hud": tm.vfr_hud,
    "sys_status": tm.sys_status,
    "battery_status": tm.battery_status,
}


class LoiterHost(Protocol):
    """What a loiter centre, radius or altitude from the ground needs of the supervisor."""

    def loiter_plan(self, center: tuple[float, float] | None,
                    shape: LoiterShape | None) -> LoiterPlan | str:
        """The loiter round ``center`` (latitude, longitude; None: here) shaped ``shape``
        as it will be flown (local metres, the radius raised to the minimum), or why it is
        refused."""


def _whole_or(value: float, default: int) -> int:
    """``value`` as a whole number in [0, 65535], else ``default``."""
    if not math.isfinite(value) or value != math.floor(value) or not 0 <= value <= 65535:
        return default
    return int(value)


class GroundStation:
    """The ground link of one aircraft (MAVLink system ``settings.system_id``)."""

    def __init__(self, settings: GcsSettings, *, key: bytes | None = None,
                 link: GcsLink | None = None, route: RouteHost | None = None) -> None:
        self.settings = settings
        self.key = key
        self.link = link or GcsLink(settings, key=key)
        self.rates = dict(settings.rates)
        self._due = {name: Periodic(1.0 / rate) for name, rate in self.rates.items()
                     if rate > 0 and name in BUILDERS}
        self.params = ParamTable(
            [Param(p, self.rates.get(k, 0.0), 0.0, settings.max_rate_hz, True)
             for p, k in RATE_PARAMS.items()]
            + [Param("GCS_SYSID", settings.system_id, 1, 254, False, integer=True),
               Param("GCS_SIGNING", 1.0 if key is not None else 0.0, 0, 1, False,
                     integer=True)])
        self._texts = tm.TextLimiter(settings.statustext_per_s)
        self._pending: list[tuple[int, str]] = []
        self._prev: tm.Snapshot | None = None
        self._seq = 0
        self._limited = RateLimitedLogger(log, interval_s=10.0)
        self.counters: Counter[str] = Counter()
        #: when the last HEARTBEAT from a ground station was heard (None: never)
        self.gcs_heard: float | None = None
        self._now = 0.0
        self._text_id = 0  # the id of the last chunked STATUSTEXT
        self._settings: SettingsHost | None = None
        self._loiter: LoiterHost | None = None
        #: the mission protocol for the route of ``route`` (:meth:`attach_route`)
        self.missions = MissionProtocol(route, lambda m: self.link.send(m, self._now),
                                        self._text)
        if key is None:
            log.warning("ground link %s: no gcs.key_file: commands are accepted unsigned",
                        settings.url)

    def attach_route(self, route: RouteHost) -> None:
        """Serve the mission protocol for ``route`` (the supervisor, once built)."""
        self.missions.host = route

    def attach_loiter(self, host: LoiterHost) -> None:
        """Check and convert the loiter centres the ground gives with ``host`` (the
        supervisor); without one only "loiter here" (no centre) is accepted."""
        self._loiter = host

    def attach_settings(self, host: SettingsHost) -> None:
        """Serve ``host``'s settings as parameters after the ground link's own."""
        self._settings = host
        self.params.extend(host_params(host))

    @property
    def refused_signature(self) -> int:
        """Ground messages refused for a missing, bad or replayed signature."""
        return self.counters["unsigned"] + self.counters["bad_signature"]

    # -- in --------------------------------------------------------------------------
    def receive(self, now: float) -> list[OperatorCommand]:
        """Read the link and return the operator commands it brought (at most
        ``max_commands_per_tick``), answering each command with a COMMAND_ACK."""
        ops: list[OperatorCommand] = []
        self._now = now
        for msg in self.link.poll(now):
            try:
                op = self._handle(msg, len(ops), now)
            except Exception as exc:  # a message this code did not foresee: not the tick's end
                self.counters["handler_errors"] += 1
                self._limited.error("handler", "ground link: %s from system %d not handled: "
                                    "%r", msg.get_type(), msg.get_srcSystem(), exc, now=now)
                continue
            if op is not None:
                ops.append(op)
        if self.link.up:
            self.missions.update(now)
        return ops

    def _handle(self, msg: Any, forwarded: int, now: float) -> OperatorCommand | None:
        """Answer one message; the operator command it carries, if any."""
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.gcs_heard = now
            return None
        if kind not in PROTECTED and kind not in READ_ONLY:
            self.counters["ignored"] += 1
            return None
        if not self._for_me(msg):
            self.counters["not_for_me"] += 1
            return None
        if kind in MISSION_READS:
            self.missions.handle(msg, now)
            return None
        if kind in READ_ONLY:
            self._read_params(msg, kind, now)
            return None
        if kind in ("COMMAND_LONG", "COMMAND_INT") and int(msg.command) in READ_ONLY_COMMANDS:
            self._request(msg, now)
            return None
        if self.key is not None and not getattr(msg, "_signed", False):
            self._refuse_signature(msg, kind, now)
            return None
        if kind in ("COMMAND_LONG", "COMMAND_INT") and \
                int(msg.command) == mav.MAV_CMD_DO_SET_MISSION_CURRENT:
            why = self.missions.set_current(_whole_or(float(msg.param1), -1), now)
            self._ack(msg, mav.MAV_CMD_DO_SET_MISSION_CURRENT,
                      mav.MAV_RESULT_ACCEPTED if why is None else mav.MAV_RESULT_DENIED, now)
            return None
        if kind in ("COMMAND_LONG", "COMMAND_INT") and int(msg.command) == CMD_LOITER:
            return self._command(msg, CMD_LOITER, self._loiter_here(kind, msg), forwarded, now)
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            cmd = int(msg.command)
            return self._command(msg, cmd, map_command(cmd, float(msg.param1),
                                                       float(msg.param2)), forwarded, now)
        if kind == "SET_MODE":
            return self._command(msg, mav.MAVLINK_MSG_ID_SET_MODE,
                                 map_mode(float(msg.base_mode), float(msg.custom_mode)),
                                 forwarded, now)
        if kind == "PARAM_SET":
            self._set_param(msg, now)
            return None
        if kind in MISSION_WRITES:
            self.missions.handle(msg, now)
            return None
        self.counters["unsupported"] += 1
        return None

    def _loiter_here(self, kind: str, msg: Any) -> Mapped:
        """MAV_CMD_NAV_LOITER_UNLIM: "here", or a given centre, radius, direction or
        altitude the supervisor checks (the centre's circle inside the geofence, the radius
        raised to what the airframe and the formation fly, the altitude between the fence's
        floor and ceiling); refusals counted as ``loiter_refused``."""
        m = map_loiter_message(kind, msg)
        if m.command is not None and (m.center is not None or m.shape is not None):
            found = (self._loiter.loiter_plan(m.center, m.shape) if self._loiter is not None
                     else "no supervisor to check a loiter centre, radius or altitude: send "
                          "0 or NaN for here and the defaults")
            if isinstance(found, str):
                m = Mapped(None, 0, mav.MAV_RESULT_DENIED, f"loiter: {found}")
            else:
                m = Mapped(m.command, 0, m.result, found.note, center=found.center,
                           shape=m.shape and LoiterShape(found.radius, found.direction,
                                                         found.altitude, relative=False))
        if m.command is None:
            self.counters["loiter_refused"] += 1
        return m

    def _for_me(self, msg: Any) -> bool:
        """Whether ``msg`` is addressed to this aircraft (or to every system)."""
        target = getattr(msg, "target_system", 0)
        comp = getattr(msg, "target_component", 0)
        return target in (0, self.settings.system_id) and comp in (0,
                                                                   self.settings.component_id)

    def _refuse_signature(self, msg: Any, kind: str, now: float) -> None:
        signed = bool(msg._header.incompat_flags & mav.MAVLINK_IFLAG_SIGNED)
        why = "bad or replayed signature" if signed else "unsigned"
        self.counters["bad_signature" if signed else "unsigned"] += 1
        self._limited.warning(("refused", why), "ground link: %s %s from system %d refused "
                              "(%d refused so far)", why, kind, msg.get_srcSystem(),
                              self.refused_signature, now=now)
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._ack(msg, int(msg.command), mav.MAV_RESULT_DENIED, now)
        elif kind == "SET_MODE":
            self._ack(msg, mav.MAVLINK_MSG_ID_SET_MODE, mav.MAV_RESULT_DENIED, now)
        elif kind in ("MISSION_COUNT", "MISSION_CLEAR_ALL"):
            self.link.send(mav.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), mav.MAV_MISSION_DENIED,
                int(msg.mission_type)), now)
        self._text(mav.MAV_SEVERITY_WARNING, f"refused {why} {kind}")

    def _command(self, msg: Any, cmd: int, m: Mapped, forwarded: int,
                 now: float) -> OperatorCommand | None:
        """Answer command ``cmd`` (a MAV_CMD, or SET_MODE's message id) meaning ``m``; the
        operator command for the rules when it is one and there is room this tick."""
        if forwarded >= self.settings.max_commands_per_tick:
            self.counters["flood"] += 1
            self._limited.warning("flood", "ground link: more than %d commands in one tick: "
                                  "the rest answered 'temporarily rejected'",
                                  self.settings.max_commands_per_tick, now=now)
            self._ack(msg, cmd, mav.MAV_RESULT_TEMPORARILY_REJECTED, now)
            return None
        self._ack(msg, cmd, m.result, now)
        if m.command is None:
            self.counters["denied" if m.result == mav.MAV_RESULT_DENIED
                          else "unsupported"] += 1
            self._limited.info(("command", cmd), "ground link: command %d from system %d "
                               "refused: %s", cmd, msg.get_srcSystem(), m.reason, now=now)
            self._text(mav.MAV_SEVERITY_WARNING, f"refused: {m.reason}")
            return None
        self.counters["commands"] += 1
        self._seq = (self._seq + 1) % 65536
        log.info("ground link: %s (%d) from system %d%s", m.command, m.argument,
                 msg.get_srcSystem(), f": {m.reason}" if m.reason else "")
        if m.reason:  # accepted, with something changed (a loiter radius raised)
            self._text(mav.MAV_SEVERITY_INFO, m.reason)
        shape = ((m.shape.radius, m.shape.direction, m.shape.altitude)
                 if m.shape is not None else None)
        return OperatorCommand(seq=GCS_SEQ_BASE + self._seq, command=m.command,
                               argument=m.argument, center=m.center, shape=shape,
                               source="gcs")

    def _read_params(self, msg: Any, kind: str, now: float) -> None:
        """PARAM_REQUEST_LIST: every PARAM_VALUE; PARAM_REQUEST_READ: the one asked for."""
        if kind == "PARAM_REQUEST_LIST":
            for name in self.params.names():
                self.link.send(self.params.value_msg(name), now)
            return
        index = int(msg.param_index)
        p = self.params.by_index(index) if index >= 0 else self.params.get(
            param_name(msg.param_id))
        if p is None:
            self.counters["unknown_param"] += 1
            return
        self.link.send(self.params.value_msg(p.name), now)

    def _set_param(self, msg: Any, now: float) -> None:
        """PARAM_SET: set and apply, or refuse with the reason; PARAM_VALUE either way
        (of the value that now holds) when the parameter exists."""
        name = param_name(msg.param_id)
        value = float(msg.param_value)
        old = self.params.get(name)
        why = self.params.set(name, value)
        if why is None and name not in RATE_PARAMS and old is not None:
            # in range: the supervisor checks it as the config file would, and applies it
            why = (self._settings.set_setting(name, value) if self._settings is not None
                   else f"{name}: no supervisor attached")
            if why is not None:
                self.params.restore(old)
        if why is not None:
            self.counters["param_refused"] += 1
            self._limited.info(("param", name), "ground link: parameter set refused: %s", why,
                               now=now)
            self._text(mav.MAV_SEVERITY_WARNING, f"refused: {why}")
        else:
            self.counters["param_set"] += 1
            if name in RATE_PARAMS:
                self._apply_rate(RATE_PARAMS[name], value)
            log.info("ground link: %s set to %g from system %d", name, value,
                     msg.get_srcSystem())
        if self.params.get(name) is not None:
            self.link.send(self.params.value_msg(name), now)

    def _apply_rate(self, key: str, rate: float) -> None:
        self.rates[key] = rate
        if rate > 0:
            self._due[key] = Periodic(1.0 / rate)
        else:
            self._due.pop(key, None)

    def _request(self, msg: Any, now: float) -> None:
        """MAV_CMD_REQUEST_MESSAGE (AUTOPILOT_VERSION, HOME_POSITION),
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES and MAV_CMD_GET_HOME_POSITION."""
        cmd = int(msg.command)
        wanted = float(msg.param1) if cmd == mav.MAV_CMD_REQUEST_MESSAGE else None
        if cmd == mav.MAV_CMD_GET_HOME_POSITION or wanted == mav.MAVLINK_MSG_ID_HOME_POSITION:
            home = self.home_position()
            self._ack(msg, cmd, mav.MAV_RESULT_ACCEPTED if home is not None
                      else mav.MAV_RESULT_TEMPORARILY_REJECTED, now)
            if home is not None:
                self.link.send(home, now)
            return
        if wanted is not None and wanted != mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.counters["unsupported"] += 1
            self._ack(msg, cmd, mav.MAV_RESULT_UNSUPPORTED, now)
            return
        self._ack(msg, cmd, mav.MAV_RESULT_ACCEPTED, now)
        self.link.send(self.autopilot_version(), now)

    def home_position(self) -> mav.MAVLink_home_position_message | None:
        """HOME_POSITION: where the route's relative altitudes and return home start from
        (None: not known yet)."""
        host = self.missions.host
        home = host.route_home() if host is not None else None
        if home is None:
            return None
        return mav.MAVLink_home_position_message(
            round(home.lat_deg * 1e7), round(home.lon_deg * 1e7), round(home.alt_m * 1000.0),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    def autopilot_version(self) -> mav.MAVLink_autopilot_version_message:
        """AUTOPILOT_VERSION: the capability bits and the supervisor's version."""
        parts = ([int(x) for x in __version__.split(".")[:3] if x.isdigit()] + [0, 0, 0])[:3]
        sw = (parts[0] << 24) | (parts[1] << 16) | (parts[2] << 8) | 0xFF  # 0xFF: release
        return mav.MAVLink_autopilot_version_message(
            CAPABILITIES, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
            self.settings.system_id, [0] * 18)

    def _ack(self, msg: Any, command: int, result: int, now: float) -> None:
        self.link.send(command_ack(command, result, msg.get_srcSystem(),
                                   msg.get_srcComponent()), now)

    def _text(self, severity: int, text: str) -> None:
        self._pending.append((severity, text))

    # -- out -------------------------------------------------------------------------
    def publish(self, snap: tm.Snapshot) -> None:
        """Send the telemetry due at ``snap.now`` and the STATUSTEXT lines (changes since
        the last snapshot, refusals since the last tick), rate-limited."""
        now = snap.now
        if not self.link.up:
            self._pending.clear()
            self._prev = snap
            return
        for name, due in self._due.items():
            if due.due(now):
                msg = BUILDERS[name](snap)
                if msg is not None:
                    self.link.send(msg, now)
                if name == "heartbeat":
                    current = self.missions.current_message()
                    if current is not None:
                        self.link.send(current, now)
        lines = tm.changes(self._prev, snap) + self._pending
        self._pending = []
        self._prev = snap
        for severity, text in lines:
            if self._texts.allow(now):
                self._text_id += 1
                for chunk in tm.statustext_chunks(severity, text, self._text_id):
                    self.link.send(chunk, now)
            else:
                self.counters["statustext_dropped"] += 1

    def close(self) -> None:
        """Close the link."""
        self.link.close()
