"""Sending a frame at a fixed rate from a loop that ticks at its own.

Each next send time is the previous *target* plus the period, not the tick's time plus the
period: the latter loses a little of every period (the tick comes a float rounding or a
little jitter after the target), and when the loop and the frame run at the same rate every
other tick falls just short, halving the rate (10 Hz own-state frames went out at 4.6 Hz on
the bench). A tick up to a quarter period early still sends, so jitter around the target
does not skip a period either; a schedule that fell more than a period behind (a stalled
loop) restarts from the tick instead of sending a burst to catch up. Time is passed in.
"""

from __future__ import annotations

import math


class Periodic:
    """Due every ``period_s`` seconds, on a schedule started by the first ``due`` call."""

    def __init__(self, period_s: float) -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period must be finite and > 0 s, not {period_s!r}")
        self.period_s = period_s
        self._early = 0.25 * period_s
        self._next: float | None = None

    def due(self, now: float) -> bool:
        """Whether to send at ``now``; if so the schedule moves on one period."""
        nxt = self._next
        if nxt is None:
            self._next = now + self.period_s
            return True
        if now < nxt - self._early:
            return False
        nxt += self.period_s
        self._next = nxt if nxt > now else now + self.period_s
        return True

    def reset(self) -> None:
        """Start again: the next ``due`` sends at once."""
        self._next = None
