"""The wind triangle: from the modules' ground track to the autopilot's heading and airspeed.

Every module reasons over the ground: formation slots, collision geometry and routes move
with the earth, so their proposals are a ground *course* and a ground *speed*. The
autopilot, like any fixed-wing autopilot, holds a true *heading* and an *airspeed* (the
contract's ``TargetHeading`` and ``TargetSpeed``). In still air they are the same; in a
5 m/s crosswind at 20 m/s a course flown as a heading drifts 14 degrees off, and a ground
speed flown as an airspeed is 5 m/s off in a head- or tailwind, which a formation keeper
then carries as a standing slot error.

:class:`WindEstimator` estimates the wind from the own telemetry (ground velocity minus air
velocity, filtered); :func:`air_targets` turns a course and ground speed into the heading
and airspeed that fly them in that wind. Pure computation; time is passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from supervisor.model import AircraftLimits, LocalState, wrap_2pi, wrap_pi
from supervisor.navigation.guidance import clamp_speed


@dataclass(frozen=True, slots=True)
class Wind:
    """Wind velocity (m/s, the direction the air moves to: east and north components).

    ``gust_east`` and ``gust_north`` are how far the last seconds' wind differs from that
    mean (:class:`WindEstimator`'s fast filter less its slow one): a formation's aircraft fly
    in the same air, so a gust the follower meets now is, about, one its leader met too,
    after the leader's last report (:mod:`supervisor.formation.predictive`)."""

    east: float
    north: float
    gust_east: float = 0.0
    gust_north: float = 0.0

    @property
    def speed(self) -> float:
        return math.hypot(self.east, self.north)

    def recent(self) -> Wind:
        """The wind of the last seconds: the mean with the gust in it (no gust left over)."""
        return Wind(self.east + self.gust_east, self.north + self.gust_north)

    def along_right(self, course: float) -> tuple[float, float]:
        """The wind's components (m/s) along ``course`` and to its right."""
        fx, fy = math.sin(course), math.cos(course)
        return self.east * fx + self.north * fy, self.east * fy - self.north * fx


class WindEstimator:
    """Wind from successive own samples: ``ground velocity - airspeed * heading vector``.

    First-order filtered with time constant ``tau_s`` (the estimate follows the real wind,
    not the gusts and the sideslip of each manoeuvre), and again with ``gust_tau_s`` for the
    gust: the fast filter less the slow one (:attr:`Wind.gust_east`), held while the heading
    turns faster than ``gust_max_turn_rate``. No estimate until
    ``settle_s`` of valid samples have been taken; samples with a non-finite value or an
    airspeed below ``min_airspeed`` (on the ground, sensor fault) are skipped and counted,
    and a gap longer than ``max_gap_s`` starts the estimate again. Implausible winds (above
    ``max_wind``) are rejected: a wrong heading or airspeed must not steer the aircraft.
    """

    def __init__(self, *, tau_s: float = 10.0, settle_s: float = 3.0, min_airspeed: float = 5.0,
                 max_wind: float = 25.0, max_gap_s: float = 5.0,
                 gust_tau_s: float = 1.0, gust_max_turn_rate: float = math.radians(1.5)
                 ) -> None:
        if not (tau_s > 0.0 and settle_s >= 0.0 and min_airspeed > 0.0 and max_wind > 0.0
                and max_gap_s > 0.0 and gust_tau_s > 0.0 and gust_max_turn_rate > 0.0):
            raise ValueError("wind estimator parameters must be positive")
        self.tau_s = tau_s
        self.gust_tau_s = gust_tau_s
        self.gust_max_turn_rate = gust_max_turn_rate
        self._fe = self._fn = 0.0
        self._heading: float | None = None
        self._turn_rate = 0.0  # the heading's rate, filtered over gust_tau_s
        self.settle_s = settle_s
        self.min_airspeed = min_airspeed
        self.max_wind = max_wind
        self.max_gap_s = max_gap_s
        self._e = self._n = 0.0
        self._t: float | None = None
        self._valid_for = 0.0
        self.rejected = 0

    def reset(self) -> None:
        self._e = self._n = 0.0
        self._fe = self._fn = 0.0
        self._heading = None
        self._turn_rate = 0.0
        self._t = None
        self._valid_for = 0.0

    def update(self, t: float, ground_speed: float, course: float, airspeed: float,
               heading: float) -> None:
        """Take one own sample valid at ``t`` (s); angles in radians."""
        values = (t, ground_speed, course, airspeed, heading)
        if not all(math.isfinite(v) for v in values) or airspeed < self.min_airspeed:
            self.rejected += 1
            return
        we = ground_speed * math.sin(course) - airspeed * math.sin(heading)
        wn = ground_speed * math.cos(course) - airspeed * math.cos(heading)
        if math.hypot(we, wn) > self.max_wind:
            self.rejected += 1
            return
        if self._t is None or t - self._t > self.max_gap_s or t < self._t:
            self._e, self._n, self._valid_for = we, wn, 0.0
            self._fe, self._fn = we, wn
            self._turn_rate = 0.0
        else:
            dt = t - self._t
            gust = (self._fe - self._e, self._fn - self._n)
            a = dt / (self.tau_s + dt)
            self._e += a * (we - self._e)
            self._n += a * (wn - self._n)
            a = dt / (self.gust_tau_s + dt)
            if self._heading is not None and dt > 0.0:
                rate = wrap_pi(heading - self._heading) / dt
                self._turn_rate += a * (rate - self._turn_rate)
            if abs(self._turn_rate) > self.gust_max_turn_rate:
                # Turning, the triangle's samples carry the sideslip and the lag between
                # the GPS course and the heading (a rotating error of about a metre per
                # second in a formation turn): the gust is held as it was before the turn.
                self._fe, self._fn = self._e + gust[0], self._n + gust[1]
            else:
                self._fe += a * (we - self._fe)
                self._fn += a * (wn - self._fn)
            self._valid_for += dt
        self._t = t
        self._heading = heading

    def wind(self, now: float) -> Wind | None:
        """The estimate at ``now``, or None before it settled or after a gap."""
        if self._t is None or self._valid_for < self.settle_s or now - self._t > self.max_gap_s:
            return None
        return Wind(self._e, self._n, self._fe - self._e, self._fn - self._n)


def air_targets(course: float, ground_speed: float | None, wind: Wind | None,
                limits: AircraftLimits, airspeed_now: float | None = None
                ) -> tuple[float, float | None]:
    """The (true heading rad, airspeed m/s) that fly ``course`` at ``ground_speed`` in
    ``wind``.

    The airspeed is what the ground speed needs (``|V_g - W|``), clamped to the airframe's
    speed range; the heading then holds the track at that airspeed (crab
    ``asin(-W_cross / V_a)``), so a clamped speed costs ground speed, never the track. With
    no ground speed to fly, the crab is taken at ``airspeed_now`` (else the cruise speed)
    and no airspeed is returned. Without a wind estimate: the course and ground speed as
    they are. A crosswind stronger than the airspeed cannot be crabbed: the heading turns
    square into it (the best the aircraft can do).
    """
    if wind is None:
        return course, ground_speed
    w_along, w_right = wind.along_right(course)
    if ground_speed is None:
        va = airspeed_now if airspeed_now and math.isfinite(airspeed_now) else limits.cruise_speed
        speed_out = None
    else:
        va = clamp_speed(math.hypot(ground_speed - w_along, w_right), limits)
        speed_out = va
    crab = math.asin(max(-1.0, min(1.0, -w_right / va)))
    return wrap_2pi(course + crab), speed_out


def ground_speed_bounds(course: float, wind: Wind | None, limits: AircraftLimits, *,
                        reserve: float = 0.0) -> tuple[float, float]:
    """The ground speeds (m/s) the airframe can fly along ``course`` in ``wind``.

    The airspeed range ``[min_speed + reserve, max_speed - reserve]`` turned into ground
    speed along the course: the air velocity cancels the crosswind (``W_cross``) and the rest
    adds to the along-track wind (``V_g = sqrt(V_a^2 - W_cross^2) + W_along``). Every module
    reasons over the ground, so this, not the airspeed range, is what their speeds must stay
    within: into an 8 m/s headwind a 15-28 m/s airframe makes 7-20 m/s over the ground, with
    it 23-36 m/s. Without a wind estimate: the airspeed range itself. Never negative (a
    course the wind blows the aircraft backwards along is flown at zero ground speed, the
    best it can do); ``reserve`` is clipped so the range never inverts.
    """
    lo_a = limits.min_speed + reserve
    hi_a = limits.max_speed - reserve
    if lo_a > hi_a:
        lo_a = hi_a = 0.5 * (limits.min_speed + limits.max_speed)
    if wind is None:
        return lo_a, hi_a
    w_along, w_cross = wind.along_right(course)
    w_cross2 = w_cross * w_cross

    def along(va: float) -> float:
        return math.sqrt(max(va * va - w_cross2, 0.0)) + w_along

    return max(along(lo_a), 0.0), max(along(hi_a), 0.0)


def air_heading(s: LocalState, wind: Wind) -> tuple[float, float]:
    """The (airspeed m/s, air heading rad) of a state's ground velocity in ``wind``: what
    the aircraft itself flies (a banked turn turns this heading at a steady rate, not the
    ground course)."""
    ax, ay = s.ve - wind.east, s.vn - wind.north
    return math.hypot(ax, ay), math.atan2(ax, ay)


def predict_in_wind(s: LocalState, heading_rate: float, wind: Wind, t: float) -> LocalState:
    """Project ``s`` to time ``t``: constant airspeed, air heading turning at
    ``heading_rate`` (rad/s, + clockwise), drifting with ``wind``.

    A fixed wing turns at a steady bank, so its *air* heading turns steadily while its
    ground course does not: into the wind the track bends faster, downwind slower, and the
    ground speed swings by twice the wind speed through a reversal. A constant ground turn
    rate and ground speed (:meth:`LocalState.predict`) gets that wrong by metres per second
    of extrapolation in an 8 m/s wind. The result's ``course``, ``ground_speed`` and
    ``turn_rate`` are the ground track's at ``t``.
    """
    dt = t - s.t
    va, psi = air_heading(s, wind)
    w = heading_rate
    if abs(w) < 1e-6:
        psi2 = psi
        ax, ay = va * math.sin(psi) * dt, va * math.cos(psi) * dt
    else:
        psi2 = psi + w * dt
        ax = va / w * (math.cos(psi) - math.cos(psi2))
        ay = va / w * (math.sin(psi2) - math.sin(psi))
    gx = va * math.sin(psi2) + wind.east
    gy = va * math.cos(psi2) + wind.north
    g2 = gx * gx + gy * gy
    # d(course)/dt from the air velocity's rotation: (gy * dgx - gx * dgy) / |g|^2
    dgx, dgy = w * va * math.cos(psi2), -w * va * math.sin(psi2)
    course_rate = (gy * dgx - gx * dgy) / g2 if g2 > 1e-6 else 0.0
    # dataclasses.replace(s, every field but vertical_speed), without its field walk
    return type(s)(s.x + ax + wind.east * dt, s.y + ay + wind.north * dt,
                   s.z + s.vertical_speed * dt, math.sqrt(g2),
                   wrap_2pi(math.atan2(gx, gy)) if g2 > 1e-12 else s.course,
                   s.vertical_speed, t, course_rate)
