"""Guidance: route following, loiter and return home, as heading/altitude/speed proposals.

The supervisor commands the autopilot with true heading, altitude and speed targets, so
guidance here turns geometry into those three numbers; the autopilot's own heading hold does
the banking. All functions are pure apart from :class:`RouteFollower`'s progress along the
route, and take the time of decision as an argument.

Route following is cross-track path following with a lookahead: on the leg from the
previous waypoint to the active one, the heading command is the leg course corrected by
``atan(e / L)`` towards the track (``e`` the signed cross-track error, ``L = max(V * T,
L_min)``, so the approach is speed-independent), capped at ``max_intercept``. The next
waypoint becomes active when the aircraft is inside the acceptance radius *or* has passed the
line through the waypoint perpendicular to the leg; an aircraft that could not turn tightly
enough to hit the waypoint therefore carries on instead of flying the thesis's "circle back"
manoeuvre.

Loiter follows a circle with the tangent course corrected by ``atan(e_r / L)`` for the
radial error, plus a lead of the turn angle flown in ``heading_lead_s`` (a proportional
heading hold lags a turning target by about its time constant; without the lead it would
settle outside the circle). The radius is at least ``loiter_radius_margin * V^2 / (g *
tan(max_bank))``: the minimum turn radius at the loiter speed, with margin for wind and the
heading-hold lag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from supervisor.geodesy import LocalFrame
from supervisor.model import AircraftLimits, G, LocalState, Mode, Module, Proposal, wrap_2pi
from supervisor.navigation.plan import Mission

#: A leg flown straight for less than this (s) between two fly-by turns the same way is
#: part of one turn (``RouteFollower.arc_end_course``): a survey U-turn's chords.
ARC_STRAIGHT_S = 2.0


@dataclass(frozen=True, slots=True)
class GuidanceParams:
    """Tuning of route following and loiter (SI units, angles in rad)."""

    #: Cross-track lookahead time (s): ``L = max(V * T, min_lookahead_m)``.
    lookahead_time_s: float = 5.0
    min_lookahead_m: float = 30.0
    #: Largest angle (rad) between the heading command and the leg course.
    max_intercept: float = math.radians(55.0)
    #: Radial-error lookahead for loiter (s, m).
    loiter_lookahead_time_s: float = 2.0
    loiter_min_lookahead_m: float = 15.0
    #: Heading lead on the loiter circle (s): about the autopilot heading-hold time constant.
    heading_lead_s: float = 2.0
    #: Loiter radius is at least this times the minimum turn radius at the loiter speed.
    loiter_radius_margin: float = 1.25
    #: Dead-reckon the own state to the decision time ``now`` if it is at most this old (s).
    predict_max_s: float = 2.0
    #: Urgency given to navigation proposals (navigation is the lowest-priority module).
    urgency: float = 0.2
    #: Fly-by turns (``RouteFollower.update(turn_rate=...)``) are anticipated for a course
    #: change of up to this much (rad); a sharper turn starts where this one would.
    max_flyby: float = math.radians(120.0)


DEFAULT_PARAMS = GuidanceParams()
DEFAULT_LIMITS = AircraftLimits()


def min_turn_radius(speed: float, limits: AircraftLimits) -> float:
    """Radius (m) of a coordinated turn at ``speed`` and the maximum bank: V^2 / (g tan phi)."""
    return speed * speed / (G * math.tan(limits.max_bank))


def clamp_speed(speed: float, limits: AircraftLimits) -> float:
    """``speed`` clamped to the airframe's speed range."""
    return min(max(speed, limits.min_speed), limits.max_speed)


def loiter_radius(radius: float, speed: float, limits: AircraftLimits,
                  params: GuidanceParams = DEFAULT_PARAMS) -> float:
    """The loiter radius actually flown: ``radius`` or the safe minimum, whichever is larger."""
    return max(radius, params.loiter_radius_margin * min_turn_radius(speed, limits))


def _direction(direction: int | str) -> int:
    if direction in (1, "cw"):
        return 1
    if direction in (-1, "ccw"):
        return -1
    raise ValueError(f"loiter direction must be 1/'cw' or -1/'ccw', not {direction!r}")


def loiter_heading(own: LocalState, center_xy: tuple[float, float], radius: float,
                   direction: int | str, speed: float, params: GuidanceParams = DEFAULT_PARAMS
                   ) -> float:
    """Heading command (rad) that brings the aircraft onto and keeps it on the circle.

    ``direction`` +1 / ``"cw"`` flies clockwise seen from above (right turns). ``radius`` is
    used as given (see :func:`loiter_radius` for the safe minimum).
    """
    sgn = _direction(direction)
    rx, ry = own.x - center_xy[0], own.y - center_xy[1]
    d = math.hypot(rx, ry)
    if d < 1e-6:
        return own.course  # at the centre every way is out: keep going
    bearing = math.atan2(rx, ry)  # from the centre to the aircraft, clockwise from north
    tangent = bearing + sgn * math.pi / 2.0
    err = d - radius
    look = max(params.loiter_lookahead_time_s * speed, params.loiter_min_lookahead_m)
    taper = min(max(2.0 - abs(err) / radius, 0.0), 1.0)  # lead only near the circle
    lead = taper * (speed / radius) * params.heading_lead_s
    return wrap_2pi(tangent + sgn * (math.atan(err / look) + lead))


def loiter(own: LocalState, center_xy: tuple[float, float], radius: float,
           direction: int | str, altitude: float, speed: float,
           limits: AircraftLimits = DEFAULT_LIMITS, params: GuidanceParams = DEFAULT_PARAMS,
           reason: str = "") -> Proposal:
    """A proposal to circle ``center_xy`` (local m) at ``altitude`` (m AMSL) and ``speed``.

    The speed is clamped to the limits and the radius raised to the safe minimum
    (:func:`loiter_radius`).
    """
    v = clamp_speed(speed, limits)
    r = loiter_radius(radius, v, limits, params)
    heading: float | None = loiter_heading(own, center_xy, r, direction, v, params)
    if heading is not None and not math.isfinite(heading):
        heading = None  # non-finite own state: no heading opinion rather than garbage
    dist = math.hypot(own.x - center_xy[0], own.y - center_xy[1])
    return Proposal(source=Module.NAVIGATION, heading=heading, altitude=altitude, speed=v,
                    urgency=params.urgency, mode=Mode.NAVIGATION,
                    reason=reason or f"loiter r={r:.0f} m, {dist - r:+.0f} m off circle")


def return_home(own: LocalState, home_xy: tuple[float, float], altitude: float, speed: float,
                loiter_radius_m: float, direction: int | str = 1,
                limits: AircraftLimits = DEFAULT_LIMITS,
                params: GuidanceParams = DEFAULT_PARAMS) -> Proposal:
    """Fly to home and loiter there: a loiter around home, whose guidance heads almost
    straight for the centre while far away and joins the circle tangentially."""
    dist = math.hypot(own.x - home_xy[0], own.y - home_xy[1])
    v = clamp_speed(speed, limits)
    r = loiter_radius(loiter_radius_m, v, limits, params)
    why = (f"return home: {dist:.0f} m to home" if dist > 1.5 * r
           else f"loiter at home r={r:.0f} m")
    return loiter(own, home_xy, r, direction, altitude, v, limits, params, reason=why)


@dataclass(frozen=True, slots=True)
class NavOutput:
    """One route-following step: the proposal and where the aircraft is on the route."""

    proposal: Proposal
    active_index: int
    cross_track_error: float  # m, positive right of the leg
    done: bool
    distance_to_waypoint: float = 0.0


@dataclass(frozen=True, slots=True)
class WaypointPassed:
    """A waypoint switch: which waypoint, how close the aircraft came, and why it switched."""

    index: int
    distance: float
    how: str  # "acceptance radius" or "passed"
    t: float


@dataclass
class RouteFollower:
    """Follows a mission's route; call :meth:`update` once per supervisor cycle.

    The first leg runs from where the aircraft is at the first update to waypoint 0. At the
    end of the route it loops (``mission.loop``), or reports ``done`` and loiters at the last
    waypoint (``end = "loiter"``/``"land"``; for ``"land"`` the caller hands over to the
    autopilot) or returns home (``end = "return_home"``).
    """

    mission: Mission
    frame: LocalFrame | None = None
    limits: AircraftLimits = field(default_factory=AircraftLimits)
    params: GuidanceParams = field(default_factory=GuidanceParams)

    def __post_init__(self) -> None:
        fr = self.frame or self.mission.frame()
        self.frame = fr
        self.points = self.mission.local_points(fr)
        self.home_xy = self.mission.home_xy(fr)
        self.passed: list[WaypointPassed] = []
        self.reset()

    def reset(self, index: int = 0) -> None:
        """Start again towards waypoint ``index`` (from wherever the aircraft then is)."""
        if not 0 <= index < len(self.points):
            raise ValueError(f"waypoint index {index} out of range 0..{len(self.points) - 1}")
        self._index = index
        self._prev: tuple[float, float] | None = None
        self._done = False
        self._switch_lead = 0.0  # m before the last waypoint passed that it switched

    @property
    def active_index(self) -> int:
        """Index of the waypoint being flown to."""
        return self._index

    @property
    def done(self) -> bool:
        """True once the last waypoint of a non-looped route has been passed."""
        return self._done

    def _advance(self, dist: float, how: str, t: float) -> None:
        self.passed.append(WaypointPassed(self._index, dist, how, t))
        b = self.points[self._index]
        if self._index == len(self.points) - 1:
            if self.mission.loop:
                self._prev, self._index = (b[0], b[1]), 0
            else:
                self._done = True
        else:
            self._prev, self._index = (b[0], b[1]), self._index + 1

    def _next_point(self, i: int) -> int | None:
        """The waypoint after ``i`` (wrapping on a looped route), None at the end."""
        if i + 1 < len(self.points):
            return i + 1
        return 0 if self.mission.loop and len(self.points) > 1 else None

    @property
    def leg_course(self) -> float | None:
        """The ground course (rad) of the leg being flown (None before the first update
        or after the end of the route)."""
        if self._done or self._prev is None:
            return None
        ax, ay = self._prev
        bx, by, _ = self.points[self._index]
        if math.hypot(bx - ax, by - ay) < 1.0:
            return None
        return wrap_2pi(math.atan2(bx - ax, by - ay))

    def switch_distance(self, own: LocalState, turn_rate: float | None = None) -> float:
        """How far (m) from the active waypoint the route switches to the next leg: its
        acceptance radius or, given the course rate ``turn_rate`` (rad/s) the aircraft turns
        at, the fly-by distance ``R tan(dchi / 2)`` (``R = V / turn_rate``) where it must
        start turning to roll out on the next leg instead of overshooting it (what
        ArduPilot's and PX4's fly-by waypoints do), whichever is larger. Capped at half of
        either leg, so no waypoint is skipped, and at ``max_flyby``'s turn."""
        i = self._index
        acc = self.mission.acceptance_of(i)
        j = self._next_point(i)
        if (turn_rate is None or not math.isfinite(turn_rate) or turn_rate <= 1e-6
                or j is None or self._prev is None):
            return acc
        b, c = self.points[i], self.points[j]
        return max(acc, self._lead(self._prev, (b[0], b[1]), (c[0], c[1]),
                                   max(own.ground_speed, 1.0) / turn_rate))

    def update(self, own: LocalState, now: float, turn_rate: float | None = None) -> NavOutput:
        """Guidance for the aircraft state ``own`` at decision time ``now`` (s).

        ``turn_rate``: the course rate (rad/s) the aircraft turns at onto a new leg (a
        formation leader paces its turns); the route then switches legs where a fly-by turn
        at that rate rolls out on the next leg (:meth:`switch_distance`). None: at the
        acceptance radius."""
        if not all(math.isfinite(v) for v in (own.x, own.y, own.course, own.ground_speed)):
            # Never turn garbage into a heading: hold the waypoint's altitude and speed only.
            i = len(self.points) - 1 if self._done else self._index
            prop = Proposal(source=Module.NAVIGATION, heading=None,
                            altitude=self.mission.waypoints[i].alt_m,
                            speed=self.mission.speed_of(i, self.limits), urgency=0.0,
                            mode=Mode.NAVIGATION, reason="own state not finite")
            return NavOutput(prop, i, 0.0, self._done, math.nan)
        s = own
        if 0.0 < now - own.t <= self.params.predict_max_s:
            s = own.predict(now)
        if self._prev is None:
            self._prev = (s.x, s.y)
        for _ in range(len(self.points) + 1):
            if self._done:
                break
            ax, ay = self._prev
            bx, by, _ = self.points[self._index]
            dist = math.hypot(bx - s.x, by - s.y)
            leg = math.hypot(bx - ax, by - ay)
            along = ((s.x - ax) * (bx - ax) + (s.y - ay) * (by - ay)) / leg if leg > 1e-6 else 0
            sd = self.switch_distance(s, turn_rate)
            if dist <= sd:
                self._switch_lead = sd
                self._advance(dist, "acceptance radius", now)
            elif leg > 1e-6 and along >= leg:
                self._switch_lead = 0.0
                self._advance(dist, "passed", now)
            else:
                break
        if self._done:
            return self._end_output(s)
        i = self._index
        ax, ay = self._prev
        bx, by, _ = self.points[i]
        dist = math.hypot(bx - s.x, by - s.y)
        leg = math.hypot(bx - ax, by - ay)
        v = self.mission.speed_of(i, self.limits)
        if leg < 1.0:
            heading, xtrack = wrap_2pi(math.atan2(bx - s.x, by - s.y)), 0.0
        else:
            ux, uy = (bx - ax) / leg, (by - ay) / leg
            xtrack = (s.x - ax) * uy - (s.y - ay) * ux  # right-hand normal (uy, -ux)
            look = max(self.params.lookahead_time_s * max(s.ground_speed, v),
                       self.params.min_lookahead_m)
            corr = min(max(math.atan(xtrack / look), -self.params.max_intercept),
                       self.params.max_intercept)
            heading = wrap_2pi(math.atan2(ux, uy) - corr)
        n = len(self.points)
        prop = Proposal(source=Module.NAVIGATION, heading=heading,
                        altitude=self.mission.waypoints[i].alt_m, speed=v,
                        urgency=self.params.urgency, mode=Mode.NAVIGATION,
                        reason=f"waypoint {i + 1}/{n}: {dist:.0f} m, xtrack {xtrack:+.1f} m")
        return NavOutput(prop, i, xtrack, False, dist)

    def upcoming_turn(self, own: LocalState, turn_rate: float | None = None
                      ) -> tuple[float, float, float] | None:
        """The next waypoint switch seen from ``own``: (distance to go before it, m; the
        ground course its turn ends on, rad: the leg after it, or the end of the chain of
        legs too short to fly straight that it turns through, :meth:`arc_end_course`; the
        turn's side, +1 right, -1 left), or None at the end of a route that does
        not loop (what follows is a loiter or a return home, not a leg). The switch comes
        at :meth:`switch_distance` (``turn_rate`` as in :meth:`update`), so the turn onto
        the next leg starts there."""
        if self._done or not all(math.isfinite(v) for v in (own.x, own.y)):
            return None
        i = self._index
        j = self._next_point(i)
        if j is None or j == i:
            return None
        bx, by, _ = self.points[i]
        cx, cy, _ = self.points[j]
        if math.hypot(cx - bx, cy - by) < 1.0:
            return None
        lead = self.switch_distance(own, turn_rate)
        dist = math.hypot(bx - own.x, by - own.y) - lead
        first = math.remainder(math.atan2(cx - bx, cy - by) - self._leg_course_raw(),
                               2.0 * math.pi)
        side = math.copysign(1.0, first) if first else 0.0
        course = self.arc_end_course((bx, by), j, own.ground_speed, turn_rate, lead_in=lead,
                                     side=side)
        return max(dist, 0.0), course, side

    def _leg_course_raw(self) -> float:
        """The course (rad) of the leg flown (``atan2`` of its ends; 0 before a leg)."""
        if self._prev is None:
            return 0.0
        ax, ay = self._prev
        bx, by, _ = self.points[self._index]
        return math.atan2(bx - ax, by - ay)

    def turn_end_course(self, own: LocalState, turn_rate: float | None,
                        side: float) -> float | None:
        """The ground course the turn under way onto the leg flown ends on (the turn to the
        ``side`` of the sign given: :meth:`arc_end_course` from the waypoint it switched
        at); None before the first leg or after the route."""
        if self._done or self._prev is None:
            return None
        return self.arc_end_course(self._prev, self._index, own.ground_speed, turn_rate,
                                   lead_in=self._switch_lead, side=side)

    def _lead(self, a: tuple[float, float], b: tuple[float, float],
              c: tuple[float, float], radius: float) -> float:
        """The fly-by lead (m) at ``b`` between legs ``a``-``b`` and ``b``-``c`` at turn
        ``radius``: ``R tan(dchi / 2)``, ``dchi`` capped at ``max_flyby``, capped at half of
        either leg; 0 for a leg under 1 m (:meth:`switch_distance` adds the acceptance
        radius)."""
        leg_in, leg_out = math.dist(a, b), math.dist(b, c)
        if leg_in < 1.0 or leg_out < 1.0:
            return 0.0
        dchi = abs(math.remainder(math.atan2(c[0] - b[0], c[1] - b[1])
                                  - math.atan2(b[0] - a[0], b[1] - a[1]), 2.0 * math.pi))
        lead = radius * math.tan(0.5 * min(dchi, self.params.max_flyby))
        return min(lead, 0.5 * leg_in, 0.5 * leg_out)

    def arc_end_course(self, start: tuple[float, float], index: int, speed: float,
                       turn_rate: float | None, *, lead_in: float = 0.0,
                       side: float = 0.0) -> float:
        """The ground course the turn onto the leg ``start`` -> waypoint ``index`` ends on.

        That leg's own course, unless the leg is too short to fly straight on for
        ``ARC_STRAIGHT_S`` (its fly-by leads, ``lead_in`` at ``start`` and the next one at
        ``index``, leave less: the heading, a lag behind its command, never settles) and
        the turn at ``index`` goes the same way: then the turn goes on onto the next leg,
        and so on, as through the chords of a survey's U-turn. Announcing only the first
        chord's course would tell followers of a turn that ends seconds before it does.
        """
        a = start
        b = (self.points[index][0], self.points[index][1])
        course = math.atan2(b[0] - a[0], b[1] - a[1])
        if turn_rate is None or not math.isfinite(turn_rate) or turn_rate <= 1e-6:
            return wrap_2pi(course)
        radius = max(speed, 1.0) / turn_rate
        i = index
        for _ in range(len(self.points)):
            j = self._next_point(i)
            if j is None or j == i:
                break
            c = (self.points[j][0], self.points[j][1])
            if math.dist(b, c) < 1.0:
                break
            d = math.remainder(math.atan2(c[0] - b[0], c[1] - b[1]) - course, 2.0 * math.pi)
            if abs(d) < 1e-3 or (side and math.copysign(1.0, d) != side):
                break
            lead_b = self._lead(a, b, c, radius)
            if math.dist(a, b) > lead_in + lead_b + speed * ARC_STRAIGHT_S:
                break  # the aircraft flies this leg straight for a while: the turn ends on it
            side = math.copysign(1.0, d)
            a, b, i, lead_in = b, c, j, lead_b
            course = math.atan2(b[0] - a[0], b[1] - a[1])
        return wrap_2pi(course)

    def _end_output(self, s: LocalState) -> NavOutput:
        last = len(self.points) - 1
        wp = self.mission.waypoints[last]
        v = self.mission.speed_of(last, self.limits)
        spec = self.mission.loiter
        if self.mission.end == "return_home":
            prop = return_home(s, self.home_xy, wp.alt_m, v, spec.radius_m, spec.direction,
                               self.limits, self.params)
            center = self.home_xy
        else:
            center = (self.points[last][0], self.points[last][1])
            prop = loiter(s, center, spec.radius_m, spec.direction, wp.alt_m, v, self.limits,
                          self.params, reason=f"route done ({self.mission.end}): loiter at "
                                              f"waypoint {last + 1}")
        dist = math.hypot(center[0] - s.x, center[1] - s.y)
        return NavOutput(prop, last, 0.0, True, dist)
