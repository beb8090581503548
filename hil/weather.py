"""The scenario's wind as a function of time: steady wind, scheduled changes, gusts.

``[wind]`` gives the steady wind at the start; each ``[[wind.changes]]`` ramps it linearly
over ``ramp_s`` from whatever the wind was at ``at_s`` to the new value; gusts are
discrete "1 - cos" gusts (the shape of MIL-F-8785C's discrete gust) of peak ``gust_speed``
lasting ``gust_period_s`` each, at random times and in random horizontal directions drawn
from the scenario seed, with quiet gaps of one to three gust lengths between them. The
mean wind and the gusts are the same everywhere (the formation spans a few hundred metres);
turbulence is on top: with ``turbulence_model = "field"`` one frozen field drifting with the
air (``hil.turbulence``), sampled where each aircraft is (:meth:`WindField.turbulence_at`);
with ``"jsbsim"`` JSBSim's own, per aircraft. Deterministic: the same scenario gives the
same wind history.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from hil.scenario import Scenario
from hil.turbulence import TurbulenceField


@dataclass(frozen=True, slots=True)
class Gust:
    """One 1-cos gust: starts at ``t0``, lasts ``length_s``, peaks at ``(north, east)``."""

    t0: float
    length_s: float
    north: float
    east: float


class WindField:
    """The scenario's wind (north, east, down; m/s, the direction the air moves to) at time
    ``t`` (:meth:`at`)."""

    def __init__(self, sc: Scenario) -> None:
        self.steady = sc.wind_ned
        self.changes = sc.wind_changes
        self.gusts: list[Gust] = []
        if sc.gust_speed > 0.0 and sc.gust_period_s > 0.0:
            rng = random.Random(f"gusts-{sc.seed}")
            t = rng.uniform(1.0, 3.0) * sc.gust_period_s
            while t < sc.duration_s:
                a = rng.uniform(0.0, 2.0 * math.pi)
                self.gusts.append(Gust(t, sc.gust_period_s, sc.gust_speed * math.cos(a),
                                       sc.gust_speed * math.sin(a)))
                t += sc.gust_period_s * (1.0 + rng.uniform(1.0, 3.0))
        self.turbulence: TurbulenceField | None = None
        if sc.turbulence > 0.0 and sc.turbulence_model == "field":
            self.turbulence = TurbulenceField.milspec(
                sc.turbulence, math.hypot(self.steady[0], self.steady[1]), sc.alt, sc.seed)

    def mean_at(self, t: float) -> tuple[float, float]:
        """The steady wind (north, east) at ``t``, with the scheduled changes ramped in."""
        n, e = self.steady[0], self.steady[1]
        for ch in self.changes:
            if t <= ch.at_s:
                break
            f = 1.0 if ch.ramp_s <= 0.0 else min(1.0, (t - ch.at_s) / ch.ramp_s)
            n, e = n + f * (ch.north - n), e + f * (ch.east - e)
        return n, e

    def at(self, t: float) -> tuple[float, float, float]:
        """The wind (north, east, down) at ``t``: steady, changes and gusts."""
        n, e = self.mean_at(t)
        for g in self.gusts:
            if g.t0 <= t < g.t0 + g.length_s:
                k = 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - g.t0) / g.length_s))
                n, e = n + k * g.north, e + k * g.east
            elif g.t0 > t:
                break
        return n, e, self.steady[2]

    def turbulence_at(self, t: float, east: float, north: float) -> tuple[float, float, float]:
        """The turbulence (north, east, down) at ``t`` where an aircraft is (local east,
        north), to add to :meth:`at`: the shared field there, zero without one. Calls must
        come in time order (the field drifts with the mean wind)."""
        if self.turbulence is None:
            return 0.0, 0.0, 0.0
        self.turbulence.drift(t, *self.mean_at(t))
        return self.turbulence.at(east, north)
