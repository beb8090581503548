"""GPS position errors the bench adds to an autopilot's reported position.

A :class:`GpsError` is the ``gps_error`` fault of a scenario for one aircraft: a constant
bias (north, east), a random walk of the error (``random_walk`` m/sqrt(s): after ``T``
seconds its spread is ``random_walk * sqrt(T)`` per axis, as a drifting receiver), and white
noise (``noise`` m sigma per axis, per sample). It is advanced with the bench's clock and
drawn from its own seeded generator, so a run is deterministic.
"""

from __future__ import annotations

import math
import random


class GpsError:
    """The position error (north, east, m) of one GPS receiver, active in
    ``[at_s, until_s)``."""

    def __init__(self, *, bias_north: float, bias_east: float, random_walk: float,
                 noise: float, at_s: float, until_s: float, seed: int | float | str,
                 fault_index: int | None = None) -> None:
        self.bias = (bias_north, bias_east)
        self.random_walk = random_walk
        self.noise = noise
        self.at_s, self.until_s = at_s, until_s
        self.fault_index = fault_index  # which scenario fault this is
        self.rng = random.Random(seed)
        self.walk = (0.0, 0.0)
        self._t: float | None = None

    def offset(self, t: float) -> tuple[float, float]:
        """The error (north, east) m of a fix taken at ``t`` (zero outside the fault)."""
        if not self.at_s <= t < self.until_s:
            return 0.0, 0.0
        if self.random_walk > 0.0:
            dt = 0.0 if self._t is None else max(t - self._t, 0.0)
            s = self.random_walk * math.sqrt(dt)
            if s > 0.0:
                self.walk = (self.walk[0] + self.rng.gauss(0.0, s),
                             self.walk[1] + self.rng.gauss(0.0, s))
        self._t = t
        n = self.bias[0] + self.walk[0]
        e = self.bias[1] + self.walk[1]
        if self.noise > 0.0:
            n += self.rng.gauss(0.0, self.noise)
            e += self.rng.gauss(0.0, self.noise)
        return n, e
