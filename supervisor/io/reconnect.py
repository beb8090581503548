"""When to reopen a failed CAN bus, and what to say about it.

A bus outage is one event however many reopen attempts it takes: it is logged once when it
starts, reminded of every ``reminder_s`` while it lasts, and logged once when the bus is back.
A bus counts as back only once it has *worked* (a frame sent or received after the reopen),
not when the socket opened: a SocketCAN socket opens on an interface that is down, and a bus
that fails again at once is the same outage, not a new one. Reopen attempts are spaced by an
exponential back-off from ``backoff_min`` to ``backoff_max`` that is reset only once the bus
has stayed up for ``stable_s``, so a flapping link is retried slowly and logged rarely.

Pure bookkeeping with the time passed in; the IO manager does the opening and closing.
"""

from __future__ import annotations

import logging
import math

from supervisor.logs import RateLimitedLogger


class Reconnect:
    """Back-off and log lines for one bus called ``name`` (``socketcan:can0``); ``label`` is
    what the lines call it (the ground link reuses this class)."""

    def __init__(self, name: str, logger: logging.Logger, *, backoff_min: float = 0.2,
                 backoff_max: float = 5.0, reminder_s: float = 30.0,
                 stable_s: float = 60.0, label: str = "CAN bus") -> None:
        if not 0.0 < backoff_min <= backoff_max:
            raise ValueError(f"back-off must be 0 < min <= max, not {backoff_min}, "
                             f"{backoff_max}")
        self.name = name
        #: what the log lines call it: "CAN bus", "ground link"
        self.label = label
        self.backoff_min, self.backoff_max = backoff_min, backoff_max
        self.reminder_s = reminder_s
        self.stable_s = stable_s
        self._log = logger
        # a flapping link (back, lost, back...) logs its pair once per reminder interval
        self._limited = RateLimitedLogger(logger, interval_s=reminder_s)
        self.down_since: float | None = None
        self.attempts = 0
        self.last_error: str | None = None
        self.next_open = -math.inf
        self._backoff = backoff_min
        self._next_reminder = math.inf
        self._back_at: float | None = None

    @property
    def in_outage(self) -> bool:
        """Whether the bus has failed and not yet worked again."""
        return self.down_since is not None

    def lost(self, now: float, reason: str) -> None:
        """The bus failed (or could not be opened) at ``now``: schedule the next attempt."""
        self.last_error = reason
        if self.down_since is None:
            self.down_since = now
            self.attempts = 0
            if self._back_at is None or now - self._back_at >= self.stable_s:
                self._backoff = self.backoff_min
            self._next_reminder = now + self.reminder_s
            self._limited.warning("lost", "%s %s down: %s (reopening with back-off up "
                                  "to %g s)", self.label, self.name, reason, self.backoff_max,
                                  now=now)
        self.next_open = now + self._backoff
        self._backoff = min(self._backoff * 2.0, self.backoff_max)

    def due(self, now: float) -> bool:
        """Whether a reopen attempt is due at ``now`` (logs the periodic reminder)."""
        if self.down_since is None:
            return False
        if now >= self._next_reminder:
            self._next_reminder = now + self.reminder_s
            self._log.warning("%s %s still down after %.0f s (%d reopen attempts): %s",
                              self.label, self.name, now - self.down_since, self.attempts,
                              self.last_error)
        return now >= self.next_open

    def attempted(self) -> None:
        """A reopen was tried (whether or not the socket opened)."""
        self.attempts += 1

    def worked(self, now: float) -> None:
        """The bus sent or received a frame at ``now``: the outage, if any, is over."""
        if self.down_since is None:
            return
        self._limited.warning("back", "%s %s back after %.1f s (%d reopen attempts)",
                              self.label, self.name, now - self.down_since, self.attempts,
                              now=now)
        self.down_since = None
        self._back_at = now
        self._next_reminder = math.inf
