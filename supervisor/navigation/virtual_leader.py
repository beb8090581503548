"""The virtual leader (``has_leader: false``, the thesis's future work).

Instead of following a real aircraft, every follower computes the same virtual point that
flies the shared mission's route from a shared start time. Its state is a pure function of
GPS time, so aircraft that hold the same mission and the same start time agree on it without
any radio traffic, and the formation holds if any one aircraft is lost.

The path is the route with fly-by arcs at the interior waypoints (at the loop's every
waypoint), tangent to both legs, so position, course and speed are continuous and the turn
rate is one a follower can fly:

* The arc radius is ``turn_radius`` (default ``1.5 * V_max^2 / (g * tan(max_bank))``, V_max the
  largest route speed). Choose it at least the minimum turn radius plus the largest lateral
  slot offset, since the inner follower flies a tighter circle. Where the legs are too short
  for the arc (its tangent points may use at most half of each adjacent leg), the radius is
  reduced there; such waypoints are listed in ``tight_turns``.
* Speed on the leg towards waypoint ``i`` (and on the arc at ``i``) is that waypoint's speed,
  or the mission default, clamped to the limits; ``speed=`` overrides all of them.
* Altitude varies linearly with path length between waypoints (stations at the arc middles).
* Open route: at the start time the leader is at the first waypoint; before it, on the
  extension of the first leg, approaching at the first speed. After the last waypoint it
  enters a loiter circle tangent to the last leg at the last waypoint (radius: the mission's
  loiter radius, at least ``turn_radius``).
* Looped route: at the start time the leader is where the turn at the first waypoint ends;
  the route repeats with period ``period_s``, before the start time as well.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from supervisor.geodesy import LocalFrame
from supervisor.model import AircraftLimits, G, LocalState, wrap_2pi, wrap_pi
from supervisor.navigation.guidance import clamp_speed
from supervisor.navigation.plan import Mission

TURN_RADIUS_MARGIN = 1.5


@dataclass(frozen=True, slots=True)
class _Seg:
    """A line (``radius == 0``) or an arc of the path, flown at constant speed."""

    t0: float  # start time relative to the start (s)
    s0: float  # start path length (m)
    length: float  # m (inf for the final loiter)
    speed: float
    x0: float  # line: start point; arc: centre
    y0: float
    course: float  # line: course; arc: bearing from the centre at the start
    radius: float = 0.0
    sgn: int = 0  # arc: +1 clockwise, -1 counter-clockwise

    def at(self, ds: float) -> tuple[float, float, float, float]:
        """Position, course and turn rate at ``ds`` metres into the segment."""
        if self.radius == 0.0:
            return (self.x0 + ds * math.sin(self.course), self.y0 + ds * math.cos(self.course),
                    self.course, 0.0)
        phi = self.course + self.sgn * ds / self.radius
        return (self.x0 + self.radius * math.sin(phi), self.y0 + self.radius * math.cos(phi),
                wrap_2pi(phi + self.sgn * math.pi / 2.0), self.sgn * self.speed / self.radius)


class VirtualLeader:
    """A virtual point flying ``mission``'s route from GPS time ``start_gps_time_s``.

    ``frame`` is the local frame of the returned states (default: the mission's home frame);
    two aircraft with different frames get the same geodetic track. ``state_at`` is a pure
    function: same mission, frame and start time give bit-identical states. ``z`` is the
    frame's up (ENU), or with ``amsl`` the altitude AMSL interpolated between the waypoints'
    own altitudes, as the supervisor's local states carry it (``supervisor.state``).
    """

    def __init__(self, mission: Mission, frame: LocalFrame | None = None,
                 start_gps_time_s: float = 0.0, speed: float | None = None,
                 limits: AircraftLimits | None = None, turn_radius: float | None = None,
                 *, amsl: bool = False) -> None:
        if not math.isfinite(start_gps_time_s):
            raise ValueError(f"start time {start_gps_time_s!r} is not finite")
        self.mission = mission
        self.frame = frame or mission.frame()
        self.limits = limits or AircraftLimits()
        self.start_gps_time_s = float(start_gps_time_s)
        pts = mission.local_points(self.frame)
        n = len(pts)
        lim = self.limits
        if speed is not None:
            if not (math.isfinite(speed) and speed > 0):
                raise ValueError(f"virtual leader speed {speed!r} must be a positive number")
            speeds = [clamp_speed(speed, lim)] * n
        else:
            speeds = [mission.speed_of(i, lim) for i in range(n)]
        self.speeds = speeds
        if turn_radius is None:
            turn_radius = TURN_RADIUS_MARGIN * max(speeds) ** 2 / (G * math.tan(lim.max_bank))
        if not (math.isfinite(turn_radius) and turn_radius > 0):
            raise ValueError(f"turn radius {turn_radius!r} must be a positive number")
        self.turn_radius = float(turn_radius)
        self.tight_turns: list[int] = []
        self.loop = bool(mission.loop and n >= 2)
        xy = [(p[0], p[1]) for p in pts]
        z = [wp.alt_m for wp in mission.waypoints] if amsl else [p[2] for p in pts]
        self._segs: list[_Seg] = []
        self._station_s: list[float] = []
        self._station_z: list[float] = []
        self._first_course = 0.0
        self._total_length = 0.0
        #: Period (s) of a looped route, None for an open one.
        self.period_s: float | None = None
        #: Time (s after the start) to the last waypoint, or the period of a loop.
        self.duration_s = 0.0
        if self.loop:
            self._build_loop(xy, z)
        else:
            self._build_open(xy, z, mission.home_xy(self.frame))
        self._t0s = [sg.t0 for sg in self._segs]

    # -- construction ----------------------------------------------------------------------
    def _corner(self, p_prev: tuple[float, float], p: tuple[float, float],
                p_next: tuple[float, float], index: int
                ) -> tuple[tuple[float, float], tuple[float, float], _Seg | None]:
        """Tangent points and arc (None for a straight pass) of the fly-by at ``p``."""
        l1 = math.hypot(p[0] - p_prev[0], p[1] - p_prev[1])
        l2 = math.hypot(p_next[0] - p[0], p_next[1] - p[1])
        c1 = math.atan2(p[0] - p_prev[0], p[1] - p_prev[1])
        c2 = math.atan2(p_next[0] - p[0], p_next[1] - p[1])
        delta = wrap_pi(c2 - c1)
        if abs(delta) < 1e-9:
            return p, p, None
        half = math.tan(abs(delta) / 2.0)
        r = self.turn_radius
        if r * half > 0.5 * min(l1, l2):
            r = 0.5 * min(l1, l2) / half
            self.tight_turns.append(index)
        tlen = r * half
        a = (p[0] - tlen * math.sin(c1), p[1] - tlen * math.cos(c1))
        b = (p[0] + tlen * math.sin(c2), p[1] + tlen * math.cos(c2))
        sgn = 1 if delta > 0 else -1
        cx, cy = a[0] + sgn * r * math.cos(c1), a[1] - sgn * r * math.sin(c1)
        phi0 = math.atan2(a[0] - cx, a[1] - cy)
        arc = _Seg(0.0, 0.0, r * abs(delta), 0.0, cx, cy, phi0, r, sgn)
        return a, b, arc

    def _append(self, seg: _Seg, speed: float) -> None:
        if self._segs:
            last = self._segs[-1]
            t0, s0 = last.t0 + last.length / last.speed, last.s0 + last.length
        else:
            t0, s0 = 0.0, 0.0
        self._segs.append(_Seg(t0, s0, seg.length, speed, seg.x0, seg.y0, seg.course,
                               seg.radius, seg.sgn))

    def _line(self, a: tuple[float, float], b: tuple[float, float], speed: float) -> None:
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        if length > 1e-9:
            self._append(_Seg(0, 0, length, 0, a[0], a[1],
                              math.atan2(b[0] - a[0], b[1] - a[1])), speed)

    def _station(self, z: float) -> None:
        s = self._segs[-1].s0 + self._segs[-1].length if self._segs else 0.0
        self._station_s.append(s)
        self._station_z.append(z)

    def _station_mid_arc(self, arc: _Seg | None, z: float) -> None:
        if arc is None:
            self._station(z)
        else:
            last = self._segs[-1]
            self._station_s.append(last.s0 + last.length / 2.0)
            self._station_z.append(z)

    def _build_open(self, xy: list[tuple[float, float]], z: list[float],
                    home: tuple[float, float]) -> None:
        n = len(xy)
        if n >= 2:
            self._first_course = math.atan2(xy[1][0] - xy[0][0], xy[1][1] - xy[0][1])
        elif math.hypot(xy[0][0] - home[0], xy[0][1] - home[1]) > 1e-6:
            self._first_course = math.atan2(xy[0][0] - home[0], xy[0][1] - home[1])
        else:
            self._first_course = 0.0
        self._station(z[0])
        cur = xy[0]
        for i in range(1, n):
            if i < n - 1:
                a, b, arc = self._corner(xy[i - 1], xy[i], xy[i + 1], i)
                self._line(cur, a, self.speeds[i])
                if arc is not None:
                    self._append(arc, self.speeds[i])
                self._station_mid_arc(arc, z[i])
                cur = b
            else:
                self._line(cur, xy[i], self.speeds[i])
                self._station(z[i])
        # Loiter circle tangent to the last course at the last waypoint.
        last_course = (self._segs[-1].at(self._segs[-1].length)[2] if self._segs
                       else self._first_course)
        spec = self.mission.loiter
        r = max(spec.radius_m, self.turn_radius)
        sgn = spec.direction
        px, py = xy[-1]
        cx, cy = px + sgn * r * math.cos(last_course), py - sgn * r * math.sin(last_course)
        phi0 = math.atan2(px - cx, py - cy)
        self._append(_Seg(0, 0, math.inf, 0, cx, cy, phi0, r, sgn), self.speeds[-1])
        self.duration_s = self._segs[-1].t0

    def _build_loop(self, xy: list[tuple[float, float]], z: list[float]) -> None:
        n = len(xy)
        corners = [self._corner(xy[i - 1], xy[i], xy[(i + 1) % n], i) for i in range(n)]
        cur = corners[0][1]
        for k in range(1, n + 1):
            i = k % n
            a, _b, arc = corners[i]
            self._line(cur, a, self.speeds[i])
            if arc is not None:
                self._append(arc, self.speeds[i])
            self._station_mid_arc(arc, z[i])
            cur = corners[i][1]
        self.period_s = self._segs[-1].t0 + self._segs[-1].length / self._segs[-1].speed
        self.duration_s = self.period_s
        total = self._segs[-1].s0 + self._segs[-1].length
        # The station of waypoint 0 sits at the end (mid-arc); repeat it at the start.
        s_last, z_last = self._station_s[-1], self._station_z[-1]
        self._station_s.insert(0, s_last - total)
        self._station_z.insert(0, z_last)
        self._total_length = total

    # -- queries ---------------------------------------------------------------------------
    def state_at(self, gps_time_s: float, t: float | None = None) -> LocalState:
        """The virtual leader at GPS time ``gps_time_s``.

        ``t`` is stored as the state's time of validity (e.g. the supervisor's monotonic
        clock for the same instant); default: the GPS time itself.
        """
        tau = gps_time_s - self.start_gps_time_s
        if self.period_s is not None:
            tau = tau % self.period_s
        if tau < 0.0:  # before the start: on the extension of the first leg
            seg = self._segs[0]
            x0, y0 = (seg.x0, seg.y0) if seg.radius == 0.0 else seg.at(0.0)[:2]
            c = self._first_course
            v = seg.speed
            x, y, course, rate = x0 + v * tau * math.sin(c), y0 + v * tau * math.cos(c), c, 0.0
            s_path = 0.0
        else:
            k = max(0, bisect.bisect_right(self._t0s, tau) - 1)
            seg = self._segs[k]
            ds = (tau - seg.t0) * seg.speed
            if seg.length != math.inf:
                ds = min(ds, seg.length)
            x, y, course, rate = seg.at(ds)
            v = seg.speed
            s_path = seg.s0 + ds
        z, vz = self._altitude(s_path, v)
        return LocalState(x, y, z, v, wrap_2pi(course), vz,
                          gps_time_s if t is None else t, rate)

    def _altitude(self, s: float, v: float) -> tuple[float, float]:
        ss, zz = self._station_s, self._station_z
        if len(ss) == 1:
            return zz[0], 0.0
        if self.period_s is not None:
            s = s % self._total_length
            if s > ss[-1]:
                s -= self._total_length
        if s <= ss[0]:
            return zz[0], 0.0
        if s >= ss[-1]:
            return zz[-1], 0.0
        k = bisect.bisect_right(ss, s) - 1
        k = min(k, len(ss) - 2)
        span = ss[k + 1] - ss[k]
        slope = (zz[k + 1] - zz[k]) / span if span > 1e-9 else 0.0
        return float(np.interp(s, ss, zz)), slope * v
