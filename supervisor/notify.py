"""Telling systemd how the supervisor is doing: the ``sd_notify`` datagram protocol.

Under a ``Type=notify`` unit systemd passes ``NOTIFY_SOCKET`` (a filesystem path, or an
abstract name written ``@name``) and, when ``WatchdogSec=`` is set, ``WATCHDOG_USEC`` and
``WATCHDOG_PID``. The supervisor sends newline-separated ``KEY=value`` lines as one datagram:

* ``READY=1`` once the bus is open, the files have checked and telemetry arrived (or the grace
  period ran out, with the reason in ``STATUS=``);
* ``WATCHDOG=1`` from the control loop itself, so a stalled loop stops the pings and systemd
  kills and restarts the service;
* ``STATUS=`` with the mode and active module, shown by ``systemctl status``;
* ``STOPPING=1`` on shutdown, after the last heartbeat that releases control.

The protocol is implemented here directly instead of through the ``sdnotify`` package because
that package swallows every error with a bare ``except``; a supervisor that silently stops
talking to its watchdog is exactly what this module must make visible. Send errors are logged
(rate-limited), counted in :attr:`ServiceNotifier.failures`, and never raised: failing to
notify must never take down the control loop.

Without ``NOTIFY_SOCKET`` (run from a shell, or in tests) the notifier is a no-op that still
records every message it would have sent in :attr:`ServiceNotifier.sent`.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections import deque
from collections.abc import Callable, Mapping

from supervisor.logs import RateLimitedLogger

_log = logging.getLogger(__name__)

#: How many sent messages the notifier remembers (for tests and ``doctor``-style reporting).
HISTORY = 256

#: systemd recommends pinging at half the timeout; a third leaves room for one late tick.
PING_FRACTION = 1.0 / 3.0

Sender = Callable[[bytes], None]

# Tolerance on the ping interval, so loop ticks that add up to it in floating point count.
_EPS = 1e-6


def socket_address(name: str) -> str | bytes:
    """The ``sendto`` address for a ``NOTIFY_SOCKET`` value.

    ``@name`` is a Linux abstract socket (leading NUL byte); anything else is a filesystem
    path. Raises ``ValueError`` for an empty name or a relative path, which systemd never
    passes and which would silently go to the wrong place.
    """
    if not name:
        raise ValueError("NOTIFY_SOCKET is empty")
    if name.startswith("@"):
        return b"\0" + name[1:].encode()
    if not name.startswith("/"):
        raise ValueError(f"NOTIFY_SOCKET {name!r} is neither an absolute path nor @abstract")
    return name


def _clean_status(text: str) -> str:
    """One line of status: newlines would start a new ``KEY=value`` assignment."""
    return " ".join(text.split())


class ServiceNotifier:
    """Sends ``sd_notify`` messages to systemd, or records them when there is no socket.

    Build it with :meth:`from_env` in the service; construct it directly in tests.
    ``address`` is the raw ``NOTIFY_SOCKET`` value (``None``: no-op notifier).
    ``watchdog_usec`` is the watchdog timeout systemd enforces (``None``: no watchdog).
    ``sender`` replaces the socket (tests inject failures with it). ``clock`` only times the
    rate limit of error log lines; the watchdog is rate-limited on the ``now`` passed in.

    Thread-safe: the control loop pings while a signal handler or the main thread may send
    ``STOPPING=1``.
    """

    def __init__(
        self,
        address: str | None = None,
        *,
        watchdog_usec: int | None = None,
        sender: Sender | None = None,
        logger: logging.Logger | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        if watchdog_usec is not None and watchdog_usec <= 0:
            raise ValueError(f"watchdog_usec must be positive, not {watchdog_usec}")
        self.address = address
        self.watchdog_timeout_s: float | None = (
            watchdog_usec / 1e6 if watchdog_usec is not None else None
        )
        #: Seconds between ``WATCHDOG=1`` pings (a third of the timeout), ``None`` without one.
        self.watchdog_interval_s: float | None = (
            self.watchdog_timeout_s * PING_FRACTION if self.watchdog_timeout_s is not None else None
        )
        #: Every message sent or, for a no-op notifier, that would have been sent.
        self.sent: deque[str] = deque(maxlen=HISTORY)
        #: Messages that could not be delivered.
        self.failures = 0
        #: ``WATCHDOG=1`` pings delivered (or recorded, for a no-op notifier).
        self.pings = 0
        self.is_ready = False
        self.is_stopping = False
        self._lock = threading.Lock()
        self._last_ping: float | None = None
        self._last_status: str | None = None
        self._sock: socket.socket | None = None
        self._target: str | bytes | None = None
        self._closed = False
        self._limited = RateLimitedLogger(logger or _log, interval_s=30.0, clock=clock)
        self._sender: Sender | None = sender
        if sender is None and address is not None:
            try:
                self._target = socket_address(address)
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            except (OSError, ValueError) as exc:
                self.failures += 1
                self._limited.error("socket", "cannot use NOTIFY_SOCKET %r: %s", address, exc)
                self._target = None

    @classmethod
    def from_env(
        cls,
        environ: Mapping[str, str] | None = None,
        *,
        pid: int | None = None,
        logger: logging.Logger | None = None,
    ) -> ServiceNotifier:
        """A notifier for the service manager described by the environment.

        Reads ``NOTIFY_SOCKET``, ``WATCHDOG_USEC`` and ``WATCHDOG_PID``. The watchdog only
        applies when ``WATCHDOG_PID`` is absent or names this process (``pid``, default
        ``os.getpid()``): a child of the service must not ping for its parent. A malformed
        ``WATCHDOG_USEC`` is logged and treated as no watchdog rather than crashing startup.
        """
        env = os.environ if environ is None else environ
        log = logger or _log
        address = env.get("NOTIFY_SOCKET") or None
        usec: int | None = None
        raw = env.get("WATCHDOG_USEC")
        if raw:
            try:
                usec = int(raw)
                if usec <= 0:
                    raise ValueError("not positive")
            except ValueError:
                log.error("ignoring WATCHDOG_USEC=%r: not a positive integer", raw)
                usec = None
        wd_pid = env.get("WATCHDOG_PID")
        if usec is not None and wd_pid:
            me = os.getpid() if pid is None else pid
            if wd_pid.strip() != str(me):
                log.info("WATCHDOG_PID=%s is not this process (%d): watchdog not ours", wd_pid, me)
                usec = None
        return cls(address, watchdog_usec=usec, logger=logger)

    @property
    def enabled(self) -> bool:
        """True when messages actually go to a service manager."""
        return self._sender is not None or self._sock is not None

    @property
    def watchdog_enabled(self) -> bool:
        """True when systemd expects ``WATCHDOG=1`` pings."""
        return self.watchdog_interval_s is not None

    def _send(self, message: str) -> bool:
        with self._lock:
            self.sent.append(message)
            if self._closed:
                return False
            if self._sender is None and self._sock is None:
                if self.address is None:
                    return True  # no-op notifier: recording is all there is to do
                self.failures += 1
                self._limited.error("send", "cannot notify systemd via %r: no usable socket "
                                    "(failures: %d)", self.address, self.failures)
                return False
            data = message.encode("utf-8", errors="replace")
            try:
                if self._sender is not None:
                    self._sender(data)
                else:
                    assert self._sock is not None and self._target is not None
                    self._sock.sendto(data, self._target)
            except OSError as exc:
                self.failures += 1
                first = message.split("\n", 1)[0]
                self._limited.error(
                    "send", "cannot notify systemd (%s) via %r: %s (failures: %d)",
                    first, self.address, exc, self.failures,
                )
                return False
            return True

    def notify(self, *lines: str) -> bool:
        """Send raw ``KEY=value`` lines as one datagram; True if delivered (or recorded)."""
        return self._send("\n".join(lines))

    def ready(self, status: str) -> bool:
        """Report start-up complete (``READY=1``) with a one-line ``status``."""
        text = _clean_status(status)
        ok = self._send(f"READY=1\nSTATUS={text}")
        with self._lock:
            self.is_ready = True
            self._last_status = text
        return ok

    def status(self, text: str) -> bool:
        """Set the ``STATUS=`` line; an unchanged status is not resent (safe to call per tick)."""
        line = _clean_status(text)
        with self._lock:
            if line == self._last_status:
                return True
            self._last_status = line
        return self._send(f"STATUS={line}")

    def extend_timeout(self, seconds: float) -> bool:
        """Ask for ``seconds`` more to finish starting or stopping (``EXTEND_TIMEOUT_USEC``)."""
        if seconds <= 0:
            raise ValueError(f"extend_timeout needs a positive time, not {seconds}")
        return self._send(f"EXTEND_TIMEOUT_USEC={round(seconds * 1e6)}")

    def watchdog(self, now: float) -> bool:
        """Ping the watchdog from the control loop; call it every tick.

        Sends ``WATCHDOG=1`` at most once per :attr:`watchdog_interval_s` of ``now`` (the
        loop's monotonic clock, seconds). Returns True when a ping was sent this call. Does
        nothing when systemd set no watchdog. Call it from the loop itself, never from a side
        thread: the point is that a stalled loop stops the pings.
        """
        interval = self.watchdog_interval_s
        if interval is None:
            return False
        with self._lock:
            last = self._last_ping
            if last is not None and 0.0 <= now - last < interval - _EPS:
                return False
            self._last_ping = now
        ok = self._send("WATCHDOG=1")
        if ok:
            with self._lock:
                self.pings += 1
        return ok

    def stopping(self, status: str) -> bool:
        """Report shutdown begun (``STOPPING=1``) with a one-line ``status``."""
        text = _clean_status(status)
        ok = self._send(f"STOPPING=1\nSTATUS={text}")
        with self._lock:
            self.is_stopping = True
            self._last_status = text
        return ok

    def close(self) -> None:
        """Release the socket (idempotent); later messages are only recorded."""
        with self._lock:
            self._closed = True
            sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()

    def __enter__(self) -> ServiceNotifier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"ServiceNotifier(address={self.address!r}, "
            f"watchdog_interval_s={self.watchdog_interval_s}, failures={self.failures})"
        )
