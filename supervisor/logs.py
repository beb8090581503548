"""Logging for a service whose log is the systemd journal.

Under systemd the supervisor writes plain lines to stderr and journald stores them. A line
that starts with ``<N>`` (a syslog priority, ``sd-daemon(3)``) is stored at that priority, so
``journalctl -p warning -u uav-supervisor`` shows warnings and worse. journald adds its own
timestamps, so the prefixed format carries none. From a terminal the lines carry a
timestamp and the level name instead.

The control loop runs at tens of hertz; a fault that repeats every tick must not write a line
every tick. :class:`RateLimitedLogger` and :func:`log_once` log an event key at most once per
interval and say how many repeats they held back.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import sys
import threading
import time
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass
from typing import Any, TextIO

from supervisor.errors import ConfigError

#: syslog priorities (``<sys/syslog.h>``) of the logging levels.
SYSLOG_PRIORITY = {
    logging.CRITICAL: 2,  # LOG_CRIT
    logging.ERROR: 3,  # LOG_ERR
    logging.WARNING: 4,  # LOG_WARNING
    logging.INFO: 6,  # LOG_INFO
    logging.DEBUG: 7,  # LOG_DEBUG
}

LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warning": logging.WARNING,
          "error": logging.ERROR, "critical": logging.CRITICAL}


def syslog_priority(levelno: int) -> int:
    """The syslog priority of a logging level; levels in between round to the milder one."""
    if levelno >= logging.CRITICAL:
        return 2
    if levelno >= logging.ERROR:
        return 3
    if levelno >= logging.WARNING:
        return 4
    if levelno >= logging.INFO:
        return 6
    return 7


def under_systemd(environ: Mapping[str, str] | None = None) -> bool:
    """True when stderr goes to the journal or the process is a systemd unit.

    ``JOURNAL_STREAM`` is set when stdout/stderr are connected to journald;
    ``INVOCATION_ID`` is set for every process systemd starts as a unit.
    """
    env = os.environ if environ is None else environ
    return bool(env.get("JOURNAL_STREAM") or env.get("INVOCATION_ID"))


def print_problem(line: str, *, stream: TextIO | None = None,
                  environ: Mapping[str, str] | None = None) -> None:
    """Print one problem line (a bad config, say) to stderr, at priority "err" for the
    journal when under systemd: without the ``<3>`` prefix journald stores it at the
    stream's default, info, and ``journalctl -p warning`` shows that a start failed but not
    why."""
    out = sys.stderr if stream is None else stream
    prefix = f"<{SYSLOG_PRIORITY[logging.ERROR]}>" if under_systemd(environ) else ""
    for part in line.split("\n"):
        print(prefix + part, file=out)


def parse_level(level: int | str) -> int:
    """A logging level from a number or a name (``"warning"``); ``ConfigError`` if unknown."""
    if isinstance(level, int):
        return level
    try:
        return LEVELS[level.strip().lower()]
    except KeyError:
        raise ConfigError(
            f"unknown log level {level!r} (expected one of {', '.join(LEVELS)})"
        ) from None


class SyslogPrefixFormatter(logging.Formatter):
    """``<N>logger: message``, every line of a multi-line record prefixed.

    journald splits a stream into lines and reads the priority of each line separately, so a
    traceback keeps its priority only if every line carries the prefix.
    """

    def __init__(self) -> None:
        super().__init__("%(name)s: %(message)s")

    def format(self, record: logging.LogRecord) -> str:
        text = super().format(record)
        prefix = f"<{syslog_priority(record.levelno)}>"
        return "\n".join(prefix + line for line in text.split("\n"))


class TerminalFormatter(logging.Formatter):
    """``12:00:00.123 WARNING logger: message`` for a person at a terminal."""

    def __init__(self) -> None:
        super().__init__("%(asctime)s.%(msecs)03d %(levelname)s %(name)s: %(message)s",
                         datefmt="%H:%M:%S")


_HANDLER_MARK = "_supervisor_handler"


def setup_logging(
    level: int | str = logging.INFO,
    *,
    syslog_prefix: bool | None = None,
    stream: TextIO | None = None,
    environ: Mapping[str, str] | None = None,
    crash_tracebacks: bool | None = None,
) -> logging.Handler:
    """Configure the root logger for the supervisor's commands; returns the handler.

    ``syslog_prefix``: ``<N>`` priority prefixes for journald; ``None`` chooses them when
    :func:`under_systemd`. ``stream`` defaults to stderr (stdout stays for command output).
    ``crash_tracebacks`` (default: under systemd) enables :mod:`faulthandler`, so the
    ``SIGABRT`` systemd sends on a watchdog timeout writes every thread's Python stack to the
    journal, showing where the control loop hung. Calling it again replaces the handler it
    installed before rather than adding a second one.
    """
    lvl = parse_level(level)
    systemd = under_systemd(environ)
    prefix = systemd if syslog_prefix is None else syslog_prefix
    out = sys.stderr if stream is None else stream
    handler = logging.StreamHandler(out)
    handler.setFormatter(SyslogPrefixFormatter() if prefix else TerminalFormatter())
    setattr(handler, _HANDLER_MARK, True)
    root = logging.getLogger()
    for old in list(root.handlers):
        if getattr(old, _HANDLER_MARK, False):
            root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(lvl)
    if crash_tracebacks if crash_tracebacks is not None else systemd:
        try:
            faulthandler.enable(file=out, all_threads=True)
        except (AttributeError, ValueError, OSError):  # stream without a file descriptor
            logging.getLogger(__name__).debug("faulthandler not enabled: stream has no fileno")
    return handler


@dataclass(slots=True)
class _KeyState:
    last_logged: float
    suppressed: int = 0


class RateLimitedLogger:
    """Logs each event key at most once per ``interval_s``, counting what it held back.

    The next line that does get through for a key ends with ``(N similar suppressed in the
    last T s)``. ``now`` may be passed in (the loop's clock, so the bench stays
    deterministic); otherwise ``clock`` (default ``time.monotonic``) is read. Thread-safe.
    """

    def __init__(self, logger: logging.Logger, interval_s: float = 10.0,
                 clock: Callable[[], float] | None = None) -> None:
        if not interval_s > 0:
            raise ValueError(f"interval_s must be positive, not {interval_s}")
        self.logger = logger
        self.interval_s = interval_s
        self._clock = clock or time.monotonic
        self._keys: dict[Hashable, _KeyState] = {}
        self._lock = threading.Lock()

    def log(self, key: Hashable, level: int, msg: str, *args: Any,
            now: float | None = None, exc_info: Any = None) -> bool:
        """Log ``msg % args`` at ``level`` unless ``key`` logged within the interval.

        Returns True when the line was written.
        """
        t = self._clock() if now is None else now
        with self._lock:
            state = self._keys.get(key)
            if state is not None and 0 <= t - state.last_logged < self.interval_s:
                state.suppressed += 1
                return False
            suppressed = state.suppressed if state is not None else 0
            since = t - state.last_logged if state is not None else 0.0
            self._keys[key] = _KeyState(last_logged=t)
        if not self.logger.isEnabledFor(level):
            return False
        if suppressed:
            msg = f"{msg} ({suppressed} similar suppressed in the last {since:.0f} s)"
        self.logger.log(level, msg, *args, exc_info=exc_info)
        return True

    def debug(self, key: Hashable, msg: str, *args: Any, now: float | None = None) -> bool:
        return self.log(key, logging.DEBUG, msg, *args, now=now)

    def info(self, key: Hashable, msg: str, *args: Any, now: float | None = None) -> bool:
        return self.log(key, logging.INFO, msg, *args, now=now)

    def warning(self, key: Hashable, msg: str, *args: Any, now: float | None = None) -> bool:
        return self.log(key, logging.WARNING, msg, *args, now=now)

    def error(self, key: Hashable, msg: str, *args: Any, now: float | None = None) -> bool:
        return self.log(key, logging.ERROR, msg, *args, now=now)

    def suppressed(self) -> dict[Hashable, int]:
        """Keys with repeats held back since their last line, and how many."""
        with self._lock:
            return {k: s.suppressed for k, s in self._keys.items() if s.suppressed}

    def flush(self, level: int = logging.INFO) -> int:
        """Log one summary line per key with held-back repeats (call at shutdown).

        Returns the total number of repeats reported.
        """
        with self._lock:
            pending = [(k, s.suppressed) for k, s in self._keys.items() if s.suppressed]
            for k, _ in pending:
                self._keys[k].suppressed = 0
        for key, n in pending:
            self.logger.log(level, "%s: %d more similar messages suppressed", key, n)
        return sum(n for _, n in pending)


_once_lock = threading.Lock()
_once: dict[str, RateLimitedLogger] = {}


def log_once(logger: logging.Logger, key: Hashable, level: int, msg: str, *args: Any,
             interval_s: float = 10.0, now: float | None = None) -> bool:
    """Log through a shared :class:`RateLimitedLogger` of ``logger`` (one per logger name).

    For code that has no limiter of its own; ``interval_s`` is fixed by the first call for
    a logger. Returns True when the line was written.
    """
    with _once_lock:
        limiter = _once.get(logger.name)
        if limiter is None:
            limiter = _once[logger.name] = RateLimitedLogger(logger, interval_s)
    return limiter.log(key, level, msg, *args, now=now)


def reset_log_once() -> None:
    """Forget the shared limiters of :func:`log_once` (tests)."""
    with _once_lock:
        _once.clear()
