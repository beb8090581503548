"""SocketCAN error frames, named and logged without flooding.

A SocketCAN interface reports bus trouble as error frames (``linux/can/error.h``): the
``CAN_ERR_*`` bits of the frame's id say which classes of error happened (lost arbitration,
controller problems, protocol violations, no ACK, bus-off, ...) and bytes 0..7 give detail
for some of them (the controller's error state, the kind and place of a protocol violation,
the transceiver's wiring fault, the error counters). python-can delivers them as
``Message(is_error_frame=True)`` with the class bits in ``arbitration_id``.

A wiring fault produces thousands of them a second, so :class:`ErrorFrameLog` writes one
line per class the first time it is seen (with its detail; the controller's and the
transceiver's per state: error-warning, error-passive, back to error-active), then at most
one summary line per interval with the counts since the last one, and keeps a count per
class for the counters. A bus-off, the one class that stops the controller, gets its own ERROR line
(rate-limited too) and a restart after it a WARNING line.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from dataclasses import dataclass

from supervisor.logs import RateLimitedLogger

CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100
CAN_ERR_CNT = 0x200

#: The error classes in bit order: bit, counter name, what it means.
ERROR_CLASSES: tuple[tuple[int, str, str], ...] = (
    (CAN_ERR_TX_TIMEOUT, "tx_timeout", "TX timeout (the driver gave up sending)"),
    (CAN_ERR_LOSTARB, "lost_arbitration", "lost arbitration"),
    (CAN_ERR_CRTL, "controller", "controller problem"),
    (CAN_ERR_PROT, "protocol", "protocol violation"),
    (CAN_ERR_TRX, "transceiver", "transceiver problem"),
    (CAN_ERR_ACK, "no_ack", "no ACK on transmission (no other node on the bus?)"),
    (CAN_ERR_BUSOFF, "bus_off", "bus-off"),
    (CAN_ERR_BUSERROR, "bus_error", "bus error"),
    (CAN_ERR_RESTARTED, "restarted", "controller restarted"),
)
#: Classes whose first line is per state (their detail), not per class.
_BY_STATE = frozenset({"controller", "transceiver"})
_MEANING = {name: text for _, name, text in ERROR_CLASSES}
#: Counter names of the classes, in bit order.
CLASS_NAMES: tuple[str, ...] = tuple(name for _, name, _ in ERROR_CLASSES)

_CRTL = ((0x01, "RX buffer overflow"), (0x02, "TX buffer overflow"),
         (0x04, "RX error warning"), (0x08, "TX error warning"),
         (0x10, "RX error-passive"), (0x20, "TX error-passive"),
         (0x40, "back to error-active"))
_PROT_TYPE = ((0x01, "single bit error"), (0x02, "frame format error"),
              (0x04, "bit stuffing error"), (0x08, "cannot send dominant bit"),
              (0x10, "cannot send recessive bit"), (0x20, "bus overload"),
              (0x40, "active error announcement"), (0x80, "on transmission"))
_PROT_LOC = {0x03: "start of frame", 0x02: "ID bits 28-21", 0x06: "ID bits 20-18",
             0x04: "substitute RTR", 0x05: "identifier extension", 0x07: "ID bits 17-13",
             0x0F: "ID bits 12-5", 0x0E: "ID bits 4-0", 0x0C: "RTR", 0x0D: "reserved bit 1",
             0x09: "reserved bit 0", 0x0B: "DLC", 0x0A: "data field", 0x08: "CRC sequence",
             0x18: "CRC delimiter", 0x19: "ACK slot", 0x1B: "ACK delimiter",
             0x1A: "end of frame", 0x12: "intermission"}
_TRX = {0x04: "CAN-H not connected", 0x05: "CAN-H shorted to battery",
        0x06: "CAN-H shorted to VCC", 0x07: "CAN-H shorted to ground",
        0x40: "CAN-L not connected", 0x50: "CAN-L shorted to battery",
        0x60: "CAN-L shorted to VCC", 0x70: "CAN-L shorted to ground",
        0x80: "CAN-L shorted to CAN-H"}


@dataclass(frozen=True, slots=True)
class ErrorFrame:
    """One error frame decoded: its classes (counter names, bit order) and the detail of
    each class that has some (class name -> text)."""

    classes: tuple[str, ...]
    details: dict[str, str]
    tx_errors: int | None = None
    rx_errors: int | None = None

    def describe(self, name: str) -> str:
        """Class ``name`` as a log line reads it: its meaning and detail, if any."""
        text = _MEANING.get(name, "error frame of no known class")
        detail = self.details.get(name)
        return f"{text} ({detail})" if detail else text

    @property
    def counters_text(self) -> str:
        """``TX errors 96, RX errors 0`` when the frame carries the counters, else ``""``."""
        if self.tx_errors is None:
            return ""
        return f"TX errors {self.tx_errors}, RX errors {self.rx_errors}"


def _flags(byte: int, table: tuple[tuple[int, str], ...]) -> list[str]:
    return [text for bit, text in table if byte & bit]


def decode_error_frame(arbitration_id: int, data: bytes | bytearray) -> ErrorFrame:
    """Name the classes of an error frame and their detail bytes (``linux/can/error.h``).

    A frame shorter than the kernel's 8 bytes (a replayed log, a test) just has less
    detail. A frame with no known class bit is ``("unspecified",)``.
    """
    d = bytes(data).ljust(8, b"\0")
    classes = tuple(name for bit, name, _ in ERROR_CLASSES if arbitration_id & bit)
    details: dict[str, str] = {}
    if arbitration_id & CAN_ERR_LOSTARB and d[0]:
        details["lost_arbitration"] = f"at bit {d[0]}"
    if arbitration_id & CAN_ERR_CRTL and d[1]:
        details["controller"] = ", ".join(_flags(d[1], _CRTL)) or f"0x{d[1]:02X}"
    if arbitration_id & CAN_ERR_PROT:
        parts = _flags(d[2], _PROT_TYPE)
        if d[3]:
            parts.append(f"at {_PROT_LOC.get(d[3], f'location 0x{d[3]:02X}')}")
        if parts:
            details["protocol"] = ", ".join(parts)
    if arbitration_id & CAN_ERR_TRX and d[4]:
        details["transceiver"] = _TRX.get(d[4], f"0x{d[4]:02X}")
    tx = rx = None
    if arbitration_id & CAN_ERR_CNT:
        tx, rx = d[6], d[7]
    return ErrorFrame(classes or ("unspecified",), details, tx, rx)


class ErrorFrameLog:
    """Counts error frames per class and logs them without flooding the journal.

    ``record`` logs a class's first occurrence as one WARNING line with its detail (for
    the controller and the transceiver: each state's first occurrence), each
    bus-off as an ERROR line (at most one per ``busoff_interval_s``, with the number held
    back) and a restart after it as a WARNING line; everything else is only counted.
    ``summarize`` (called from the control loop) writes one line per ``summary_interval_s``
    with the counts per class since the previous summary, when there were any. Thread-safe:
    the receive thread records, the loop summarizes.
    """

    def __init__(self, logger: logging.Logger, *, summary_interval_s: float = 30.0,
                 busoff_interval_s: float = 10.0) -> None:
        self._log = logger
        self.summary_interval_s = summary_interval_s
        self.counts: Counter[str] = Counter({name: 0 for name in CLASS_NAMES})
        self._window: Counter[str] = Counter()
        self._summary_at: float | None = None
        self._seen: set[tuple[str, str]] = set()
        self._busoff = RateLimitedLogger(logger, interval_s=busoff_interval_s)
        self._lock = threading.Lock()

    def record(self, frame: ErrorFrame, now: float) -> None:
        """Count ``frame``'s classes; log the first of each class, bus-off and restarts."""
        with self._lock:
            first = [c for c in frame.classes if self._first(frame, c)]
            self.counts.update(frame.classes)
            # a first occurrence has its own line: the summary counts only what follows
            self._window.update(c for c in frame.classes if c not in first)
            if self._summary_at is None:
                self._summary_at = now
            busoffs = self.counts["bus_off"]
        extra = f"; {frame.counters_text}" if frame.counters_text else ""
        if "bus_off" in frame.classes:
            self._busoff.error("bus_off", "CAN bus-off (number %d since start): the "
                               "controller stopped sending and receiving after too many "
                               "errors%s", busoffs, extra, now=now)
        if "restarted" in frame.classes:
            self._busoff.warning("restarted", "CAN controller restarted after bus-off%s",
                                 extra, now=now)
        for name in first:
            if name in ("bus_off", "restarted"):
                continue
            self._log.warning("CAN error frame: %s%s (first of its kind; further ones are "
                              "counted and summarized every %.0f s)", frame.describe(name),
                              extra, self.summary_interval_s)

    def _first(self, frame: ErrorFrame, name: str) -> bool:
        """Whether class ``name`` of ``frame`` is new: the class, or for the controller and
        the transceiver (a handful of states each) the state, so that a controller going
        from error-warning to error-passive and back to error-active says so once each."""
        key = (name, frame.details.get(name, "")) if name in _BY_STATE else (name, "")
        if key in self._seen:
            return False
        self._seen.add(key)
        return True

    def snapshot(self) -> dict[str, int]:
        """The counts per class so far (every class, 0 for those not seen)."""
        with self._lock:
            return dict(self.counts)

    def summarize(self, now: float) -> str | None:
        """Log (and return) the counts since the last summary, once ``summary_interval_s``
        has passed since the first of them; None when nothing is due."""
        with self._lock:
            if self._summary_at is None or now - self._summary_at < self.summary_interval_s:
                return None
            window, self._window = self._window, Counter()
            self._summary_at = None
        if not window:
            return None
        text = ", ".join(f"{name} {n}" for name, n in sorted(window.items(),
                                                             key=lambda kv: -kv[1]))
        line = (f"CAN error frames in the last {self.summary_interval_s:.0f} s or more: "
                f"{text}")
        self._log.warning("%s", line)
        return line
