"""The ground station as the supervisor sees it: serviced twice per tick with the tick's time.

``receive(now)`` (before the rules) reads the link, answers what needs answering and returns
the operator commands for the rules; ``publish(snapshot)`` (after them) sends the telemetry
that is due and the STATUSTEXT lines. Neither blocks: see :mod:`supervisor.gcs.link`.

Security: with a signing key, a command (COMMAND_LONG, COMMAND_INT) that is unsigned, wrongly
signed or replayed (a signature timestamp not after the last one of its stream: pymavlink
checks it) is refused: ``COMMAND_ACK`` DENIED, a rate-limited STATUSTEXT and log line, and
the ``unsigned`` / ``bad_signature`` counters, whose sum goes out in SYS_STATUS.
Telemetry and the station's heartbeats may come unsigned. Without a key commands are
accepted unsigned (a warning at start). Hostile input (malformed bytes, unknown messages, a
flood of commands) is counted and logged at most once per 10 s per kind.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mav

from supervisor.gcs import telemetry as tm
from supervisor.gcs.commands import command_ack, map_command
from supervisor.gcs.link import GcsLink
from supervisor.gcs.settings import GcsSettings
from supervisor.logs import RateLimitedLogger
from supervisor.periodic import Periodic
from supervisor.rules.facts import OperatorCommand

log = logging.getLogger("supervisor.gcs")

#: Messages that act on the aircraft, so need a signature when a key is configured.
PROTECTED = frozenset({"COMMAND_LONG", "COMMAND_INT", "PARAM_SET", "SET_MODE",
                       "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM",
                       "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT"})
#: Telemetry builders by rate key (``GcsSettings.rates``), sent in this order.
BUILDERS: dict[str, Callable[[tm.Snapshot], Any]] = {
    "heartbeat": tm.heartbeat,
    "global_position_int": tm.global_position_int,
    "attitude": tm.attitude,
    "vfr_hud": tm.vfr_hud,
    "sys_status": tm.sys_status,
    "battery_status": tm.battery_status,
}


class GroundStation:
    """The ground link of one aircraft (MAVLink system ``settings.system_id``)."""

    def __init__(self, settings: GcsSettings, *, key: bytes | None = None,
                 link: GcsLink | None = None) -> None:
        self.settings = settings
        self.key = key
        self.link = link or GcsLink(settings, key=key)
        self._due = {name: Periodic(1.0 / rate) for name, rate in settings.rates.items()
                     if rate > 0 and name in BUILDERS}
        self._texts = tm.TextLimiter(settings.statustext_per_s)
        self._pending: list[tuple[int, str]] = []
        self._prev: tm.Snapshot | None = None
        self._seq = 0
        self._limited = RateLimitedLogger(log, interval_s=10.0)
        self.counters: Counter[str] = Counter()
        #: when the last HEARTBEAT from a ground station was heard (None: never)
        self.gcs_heard: float | None = None
        if key is None:
            log.warning("ground link %s: no gcs.key_file: commands are accepted unsigned",
                        settings.url)

    @property
    def refused_signature(self) -> int:
        """Ground messages refused for a missing, bad or replayed signature."""
        return self.counters["unsigned"] + self.counters["bad_signature"]

    # -- in --------------------------------------------------------------------------
    def receive(self, now: float) -> list[OperatorCommand]:
        """Read the link and return the operator commands it brought (at most
        ``max_commands_per_tick``), answering each command with a COMMAND_ACK."""
        ops: list[OperatorCommand] = []
        for msg in self.link.poll(now):
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                self.gcs_heard = now
                continue
            if kind not in PROTECTED:
                self.counters["ignored"] += 1
                continue
            if not self._for_me(msg):
                self.counters["not_for_me"] += 1
                continue
            if self.key is not None and not getattr(msg, "_signed", False):
                self._refuse_signature(msg, kind, now)
                continue
            if kind == "COMMAND_LONG":
                op = self._command(msg, len(ops), now)
                if op is not None:
                    ops.append(op)
            else:
                self.counters["unsupported"] += 1
                if kind == "COMMAND_INT":
                    self._ack(msg, int(msg.command), mav.MAV_RESULT_COMMAND_LONG_ONLY, now)
        return ops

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
        if kind == "COMMAND_LONG":
            self._ack(msg, int(msg.command), mav.MAV_RESULT_DENIED, now)
        self._text(mav.MAV_SEVERITY_WARNING, f"refused {why} {kind}")

    def _command(self, msg: Any, forwarded: int, now: float) -> OperatorCommand | None:
        cmd = int(msg.command)
        if forwarded >= self.settings.max_commands_per_tick:
            self.counters["flood"] += 1
            self._limited.warning("flood", "ground link: more than %d commands in one tick: "
                                  "the rest answered 'temporarily rejected'",
                                  self.settings.max_commands_per_tick, now=now)
            self._ack(msg, cmd, mav.MAV_RESULT_TEMPORARILY_REJECTED, now)
            return None
        m = map_command(cmd, float(msg.param1))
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
        log.info("ground link: %s (%d) from system %d", m.command, m.argument,
                 msg.get_srcSystem())
        return OperatorCommand(seq=self._seq, command=m.command, argument=m.argument)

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
        lines = tm.changes(self._prev, snap) + self._pending
        self._pending = []
        self._prev = snap
        for severity, text in lines:
            if self._texts.allow(now):
                self.link.send(tm.statustext(severity, text), now)
            else:
                self.counters["statustext_dropped"] += 1

    def close(self) -> None:
        """Close the link."""
        self.link.close()
