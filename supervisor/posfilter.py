"""Smoothing of the autopilot's reported position with its reported velocity.

A GPS position is noisy (metres, sample to sample); its velocity (Doppler, or the
autopilot's filter) is not, nearly. Collision avoidance compares two aircraft's positions,
each with its own noise: with 2.7 m of white noise on each (sigma per axis) a leader saw a
follower 31 m away that was 18 m away, counted on it to give way, and came to 8 m of it
(campaign ``weather_faults``, run 322). So the supervisor does what an autopilot's navigation
filter does with GPS: it dead-reckons its last position with the reported ground velocity
(the mean of the last two, which follows a turn's arc) and pulls it towards each new fix by
``1 - exp(-dt / tau)`` (a complementary filter: white noise shrinks by
``sqrt(alpha / (2 - alpha))``, 0.23 at 10 Hz with ``tau`` = 1 s; a velocity error ``e``
leaves ``e * tau`` behind). A fix more than ``gate_m`` off the dead-reckoned position, or
one after a gap of ``max_gap_s``, is taken as it is: the aircraft really is there (a GPS
reset, a restart), and a filter must not drag a jump out over seconds.

Every aircraft broadcasts its filtered position, so its peers receive the smoother one
too. Pure computation: time comes in with the fixes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class PositionFilterParams:
    """``tau_s``: the time constant the position follows its fixes with (0: no smoothing).
    ``gate_m``: a fix this far off the dead-reckoned position restarts the filter on it.
    ``max_gap_s``: after a longer gap between fixes the filter restarts."""

    tau_s: float = 1.0
    gate_m: float = 25.0
    max_gap_s: float = 2.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tau_s) and self.tau_s >= 0.0):
            raise ValueError(f"position filter tau_s must be finite and >= 0, not {self.tau_s}")
        if not (math.isfinite(self.gate_m) and self.gate_m > 0.0):
            raise ValueError(f"position filter gate_m must be finite and > 0, not {self.gate_m}")
        if not (math.isfinite(self.max_gap_s) and self.max_gap_s > 0.0):
            raise ValueError(
                f"position filter max_gap_s must be finite and > 0, not {self.max_gap_s}")


class PositionFilter:
    """Own horizontal position (local east/north, m) smoothed with the reported velocity.

    :meth:`update` takes each fix and returns the filtered position. ``restarts`` counts
    the fixes taken as they are after the first (a jump past the gate, a gap).
    """

    def __init__(self, params: PositionFilterParams | None = None) -> None:
        self.params = params or PositionFilterParams()
        self.restarts = 0
        self._last: tuple[float, float, float, float, float] | None = None  # t, x, y, ve, vn

    def update(self, t: float, x: float, y: float, ground_speed: float, course: float
               ) -> tuple[float, float]:
        """The filtered position for the fix ``(x, y)`` valid at ``t`` (s) with its ground
        speed (m/s) and course (rad, from north clockwise)."""
        ve, vn = ground_speed * math.sin(course), ground_speed * math.cos(course)
        last, p = self._last, self.params
        if last is None or p.tau_s == 0.0 or not (0.0 < t - last[0] <= p.max_gap_s):
            if last is not None and p.tau_s > 0.0:
                self.restarts += 1
            self._last = (t, x, y, ve, vn)
            return x, y
        t0, x0, y0, ve0, vn0 = last
        dt = t - t0
        px, py = x0 + 0.5 * (ve0 + ve) * dt, y0 + 0.5 * (vn0 + vn) * dt
        rx, ry = x - px, y - py
        if rx * rx + ry * ry > p.gate_m * p.gate_m:
            self.restarts += 1
            self._last = (t, x, y, ve, vn)
            return x, y
        alpha = 1.0 - math.exp(-dt / p.tau_s)
        fx, fy = px + alpha * rx, py + alpha * ry
        self._last = (t, fx, fy, ve, vn)
        return fx, fy
