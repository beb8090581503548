"""The IO manager: the supervisor's only door to the CAN bus.

A receive thread (python-can's ``Notifier``) decodes every frame with the contract and keeps
the latest of each frame with its receive time; event frames (operator commands) are also
queued so that none is lost between two control ticks. Bad input is counted by kind and
dropped, never raised into the loop. Send failures are counted; a bus that fails (interface
down, bus-off, a receive thread that died) is closed and reopened with exponential back-off
from the control loop's ``service()`` call, and the heartbeat says so through ``health``.
An outage is logged once when it starts, reminded of every 30 s and logged once when the bus
works again (``supervisor.io.reconnect``), however many attempts it takes.

For the bench's lock-step mode the manager runs without a thread: the caller drains the bus
with ``poll()`` at each step, so a run is deterministic.
"""

from __future__ import annotations

import errno
import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import can

from supervisor import lifecycle
from supervisor.errors import BusError, ContractError, FrameError
from supervisor.io.bus import BusConfig, open_bus
from supervisor.io.contract import BAD_FRAME_KINDS, Contract
from supervisor.io.errframes import ErrorFrameLog, decode_error_frame
from supervisor.io.reconnect import Reconnect
from supervisor.logs import RateLimitedLogger

log = logging.getLogger("supervisor.io")

_BUS_DOWN_ERRNOS = {errno.ENETDOWN, errno.ENODEV, errno.ENXIO, errno.EBADF, errno.ENETUNREACH}
EVENT_QUEUE_LEN = 64


class Received(NamedTuple):
    """One decoded frame: its values (SI per the DBC's units), receive time and count.

    A named tuple rather than a frozen dataclass: it is made for every frame received, and a
    frozen dataclass costs several times as much to build; it is just as immutable.
    """

    name: str
    values: dict[str, float]
    t: float
    seq: int
    peer_id: int | None = None


#: A Received's fields as a plain tuple: what the receive path stores for every frame.
_Fields = tuple[str, dict[str, float], float, int, int | None]
_new_tuple = tuple.__new__  # a Received from its _Fields, without __new__'s argument handling


@dataclass(frozen=True, slots=True)
class BusHealth:
    """The bus as the heartbeat reports it."""

    up: bool
    restarts: int
    bus_off: int
    last_error: str | None
    #: the controller reported bus-off and has not restarted (no frame since, no restart
    #: error frame)
    in_bus_off: bool = False


class _Listener(can.Listener):
    def __init__(self, manager: IOManager) -> None:
        self._m = manager

    def on_message_received(self, msg: can.Message) -> None:
        self._m._ingest(msg)

    def on_error(self, exc: Exception) -> None:
        self._m._fail(f"receive failed: {exc}")
        time.sleep(0.05)  # the Notifier retries at once; don't spin while the loop reopens


class IOManager:
    """Receive, check, store and send the contract's frames on one bus.

    ``clock`` stamps receive times (monotonic seconds by default; the bench passes its
    simulated clock). ``bus`` injects an already open bus (tests, bench); the manager then
    does not reopen it on failure but still counts. ``event_frames`` are queued as well as
    stored. ``opener`` opens the bus (default :func:`supervisor.io.bus.open_bus`), and
    ``backoff_s`` bounds the wait between reopen attempts.
    """

    def __init__(
        self,
        contract: Contract,
        config: BusConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        threaded: bool = True,
        bus: can.BusABC | None = None,
        event_frames: tuple[str, ...] = ("GND_OperatorCommand",),
        backoff_s: tuple[float, float] = (0.2, 5.0),
        opener: Callable[[BusConfig, list[int]], can.BusABC] | None = None,
    ) -> None:
        self.contract = contract
        self._decode = contract.decode  # bound once: it runs for every frame
        self.config = config or BusConfig()
        self._clock = clock
        self._threaded = threaded
        self._injected = bus
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        # the latest accepted frame of each name, as fields; latest() makes the Received
        # (frames arrive far more often than the control loop reads them)
        self._latest: dict[str, _Fields] = {}
        # accepted frames per name (their sum is rx_frames); every name from the start, so
        # the receive thread never grows the dict while counters reads it
        self._seq: dict[str, int] = dict.fromkeys(contract.by_name, 0)
        self._seq_view: Mapping[str, int] = MappingProxyType(self._seq)
        self._events: dict[str, deque[Received]] = {
            n: deque(maxlen=EVENT_QUEUE_LEN) for n in event_frames
        }
        self._bad: Counter[str] = Counter({k: 0 for k in BAD_FRAME_KINDS})
        self._stats: Counter[str] = Counter(
            tx_frames=0, tx_failures=0, bus_restarts=0, bus_off=0,
            events_dropped=0, open_failures=0,
        )
        self._up = False
        self._last_error: str | None = None
        self._opener = opener
        self._reconnect = Reconnect(f"{self.config.interface}:{self.config.channel}", log,
                                    backoff_min=backoff_s[0], backoff_max=backoff_s[1])
        self._worked_at = (0, 0)  # (rx, tx) frames when the bus was (re)opened
        # bad frames come in floods: one line per kind per 10 s, with the count suppressed
        self._limited = RateLimitedLogger(log, interval_s=10.0)
        # error frames: one line per class when first seen, then a summary every 30 s
        self._errors = ErrorFrameLog(log)
        self._in_bus_off = False
        self._lock = threading.Lock()
        self._closed = False

    # -- life cycle -------------------------------------------------------------------
    def start(self) -> bool:
        """Open the bus and start receiving. Returns False (and keeps retrying from
        ``service()``) if the interface cannot be opened yet."""
        lifecycle.track(self, f"IO manager on {self.config.interface}:{self.config.channel}")
        return self._open(self._clock())

    def _open(self, now: float) -> bool:
        try:
            opener = self._opener or open_bus
            bus = self._injected or opener(self.config, self.contract.frame_ids)
        except BusError as exc:
            self._stats["open_failures"] += 1
            self._last_error = str(exc)
            self._reconnect.lost(now, str(exc))
            return False
        self._bus = bus
        self.contract.reset_receivers()
        if self._threaded:
            self._notifier = can.Notifier(bus, [_Listener(self)], timeout=0.1)
        self._worked_at = (sum(self._seq.values()), self._stats["tx_frames"])
        self._up = True
        return True

    def _close_bus(self) -> None:
        if self._notifier is not None:
            self._notifier.stop(timeout=1.0)
            self._notifier = None
        if self._bus is not None and self._injected is None:
            try:
                self._bus.shutdown()
            except Exception as exc:  # closing a broken bus may fail; nothing left to do
                log.debug("closing bus: %s", exc)
        self._bus = None

    def shutdown(self) -> None:
        """Stop receiving and close the bus (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._close_bus()
        self._up = False
        lifecycle.untrack(self)

    def __enter__(self) -> IOManager:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    # -- health -----------------------------------------------------------------------
    def _fail(self, reason: str) -> None:
        """The bus failed (receive thread or send): down until ``service`` reopens it."""
        with self._lock:
            if self._up:
                self._up = False
                self._last_error = reason
                self._reconnect.lost(self._clock(), reason)

    def service(self, now: float | None = None) -> None:
        """Called once per control tick: notice a dead receive thread, reopen with back-off,
        and notice when a reopened bus works again (a frame in or out since it opened)."""
        if self._closed:
            return
        now = self._clock() if now is None else now
        self._errors.summarize(now)
        n = self._notifier
        if self._up and n is not None and n.exception is not None and n.stopped is False:
            threads = getattr(n, "_readers", [])
            if any(isinstance(t, threading.Thread) and not t.is_alive() for t in threads):
                self._fail(f"receive thread died: {n.exception}")
        rc = self._reconnect
        if self._up:
            if rc.in_outage and (sum(self._seq.values()), self._stats["tx_frames"]) \
                    != self._worked_at:
                rc.worked(now)
            return
        if self._injected is not None or not rc.due(now):
            return
        self._close_bus()
        rc.attempted()
        if self._open(now):
            self._stats["bus_restarts"] += 1
            log.debug("CAN bus %s:%s reopened", self.config.interface, self.config.channel)

    @property
    def health(self) -> BusHealth:
        """Whether the bus is up, how often it was reopened, and the last error."""
        return BusHealth(self._up, self._stats["bus_restarts"], self._stats["bus_off"],
                         self._last_error, self._in_bus_off)

    @property
    def tx_failures(self) -> int:
        """Frames that could not be sent (``counters["tx_failures"]``, without building
        every counter: the supervisor reads it every tick)."""
        return self._stats["tx_failures"]

    @property
    def counters(self) -> dict[str, int]:
        """Receive/transmit statistics; rejected frames as ``rx_bad_<kind>``, error frames
        also per class as ``rx_error_<class>`` (``rx_error_bus_off``, ...)."""
        out = {"rx_frames": sum(self._seq.values()), **self._stats}
        out.update({f"rx_bad_{k}": v for k, v in self._bad.items()})
        out["rx_bad_total"] = sum(self._bad.values())
        out.update({f"rx_error_{k}": n for k, n in self._errors.snapshot().items()})
        return out

    # -- receive ----------------------------------------------------------------------
    def poll(self, max_frames: int = 100_000) -> int:
        """Drain the bus without a thread (lock-step mode); returns frames processed."""
        bus = self._bus
        if bus is None:
            return 0
        recv, ingest = bus.recv, self._ingest
        n = 0
        try:
            while n < max_frames and (msg := recv(0.0)) is not None:
                ingest(msg)
                n += 1
        except (can.CanError, OSError) as exc:
            self._fail(f"receive failed: {exc}")
        return n

    def _ingest(self, msg: can.Message) -> None:
        """Check and store one received frame (the receive thread's, or poll's, per frame
        work: kept lean, the good path does no logging and no counter bookkeeping beyond
        the frame's sequence number)."""
        now = self._clock()
        try:
            spec, values = self._decode(
                msg.arbitration_id, msg.data, is_error_frame=msg.is_error_frame,
                is_remote_frame=msg.is_remote_frame, is_extended_id=msg.is_extended_id,
                now=now,
            )
        except FrameError as exc:
            self._reject(msg, exc)
            return
        if self._in_bus_off:
            self._in_bus_off = False  # a controller that receives is on the bus again
        name = spec.name
        seq = self._seq[name] + 1
        self._seq[name] = seq
        fields = (name, values, now, seq, spec.peer_id)
        self._latest[name] = fields
        if name in self._events:
            q = self._events[name]
            if len(q) == q.maxlen:
                self._stats["events_dropped"] += 1
            q.append(_new_tuple(Received, fields))

    def _reject(self, msg: can.Message, exc: FrameError) -> None:
        self._bad[exc.kind] += 1
        if exc.kind == "error_frame":
            self._error_frame(msg)
        else:
            self._warn(exc.kind, str(exc))

    def _error_frame(self, msg: can.Message) -> None:
        """Count an error frame per class, log it without flooding, track bus-off."""
        frame = decode_error_frame(msg.arbitration_id, msg.data)
        if "bus_off" in frame.classes:
            self._stats["bus_off"] += 1
            self._last_error = "bus-off"
            self._in_bus_off = True
        elif "restarted" in frame.classes:
            self._in_bus_off = False
        self._errors.record(frame, self._clock())

    def latest(self, name: str) -> Received | None:
        """The last accepted frame called ``name``, or None if none arrived yet."""
        fields = self._latest.get(name)
        return None if fields is None else _new_tuple(Received, fields)

    def seq(self, name: str) -> int:
        """How many frames called ``name`` were accepted (the ``seq`` of :meth:`latest`'s
        frame; 0 before the first): a cheap "anything new?" test."""
        return self._seq.get(name, 0)

    @property
    def seqs(self) -> Mapping[str, int]:
        """:meth:`seq` of every frame of the contract, as a live read-only mapping (for a
        reader that checks many frames every tick: one ``get`` each, no method call)."""
        return self._seq_view

    def age(self, name: str, now: float) -> float:
        """Seconds since frame ``name`` was last accepted (infinity if never)."""
        fields = self._latest.get(name)
        return float("inf") if fields is None else now - fields[2]

    def events(self, name: str) -> list[Received]:
        """Take every queued event frame called ``name`` (oldest first)."""
        q = self._events[name]
        out = []
        while q:
            out.append(q.popleft())
        return out

    # -- send -------------------------------------------------------------------------
    def send(self, name: str, values: dict[str, float]) -> bool:
        """Encode and send one frame; False (counted, logged) if it could not be sent."""
        try:
            frame_id, data = self.contract.encode(name, values)
        except ContractError as exc:
            self._stats["tx_failures"] += 1
            self._warn(f"encode:{name}", str(exc))
            return False
        return self.send_message(name, can.Message(arbitration_id=frame_id, data=data,
                                                   is_extended_id=False))

    def send_message(self, name: str, msg: can.Message) -> bool:
        """Send frame ``name`` already encoded as ``msg`` (counted and logged as
        :meth:`send` does); False if it could not be sent.

        For a sender that puts one unprotected frame on many buses (the bench's radio
        relays a broadcast to every other aircraft): encoded once, not once per bus. A
        protected frame's counter and CRC belong to its bus's contract: use :meth:`send`."""
        bus = self._bus
        if bus is None or not self._up:
            self._stats["tx_failures"] += 1
            return False
        try:
            bus.send(msg, timeout=self.config.tx_timeout_s)
        except (can.CanError, OSError) as exc:
            self._stats["tx_failures"] += 1
            code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
            if code in _BUS_DOWN_ERRNOS:
                self._fail(f"send failed: {exc}")
            else:
                self._warn("send", f"send {name} failed: {exc}")
            return False
        self._stats["tx_frames"] += 1
        return True

    def _warn(self, key: str, text: str) -> None:
        self._limited.warning(key, "%s", text)

    @property
    def bus(self) -> can.BusABC | None:
        """The open bus, if any (bench and tests)."""
        return self._bus
