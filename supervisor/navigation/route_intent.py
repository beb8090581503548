"""A formation leader on a mission route says what it is about to do: its route's intent.

A leader's supervisor that flies a route (``RouteFollower``) turns onto each new leg at the
formation's turn-rate limit (``Supervisor._paced``), starting where a fly-by turn at that
rate rolls out on the leg (``RouteFollower.switch_distance``), so it knows every such turn
before it flies it: it starts at the switch, turns the short way at that limit, and ends
on the air heading that flies the next leg's course in the wind estimate.
:func:`route_intent` puts that in an :class:`~supervisor.formation.intent.Intent`, sent as
``SUP_OwnIntent`` with the state (the frame the bench's leader flying legs sends,
``hil.announce``). What it cannot foretell it does not announce: joining a leg from off it
(the intercept turns in, overshoots and turns back) sends nothing, and the followers fall
back to the states alone; an announcement the leader then did not fly would have them
distrust it for a minute. Pure computation.
"""

from __future__ import annotations

import math

from supervisor.formation.intent import MAX_TURN_IN_S, AnnouncedTurn, Intent
from supervisor.model import AircraftLimits, LocalState, wrap_pi
from supervisor.wind import Wind, air_targets

#: A commanded course this far (rad) from the route's is a turn under way; a next leg this
#: little off the current one is no turn.
TURN_EPS = math.radians(1.0)
#: Further than this (m) off its leg, outside a fly-by turn, the leader is joining it:
#: nothing is announced.
ON_LEG_M = 15.0


def turn_to(delta: float, side: float) -> float:
    """The signed turn (rad, positive right) through ``delta`` (a course difference) to the
    ``side`` given (+1 right, -1 left; 0: the short way). Within ``TURN_EPS`` of none, or
    more than 1.5 pi round (the course was passed the short way: an overshoot), 0."""
    short = wrap_pi(delta)
    if abs(short) <= TURN_EPS or side == 0.0:
        return short if abs(short) > TURN_EPS else 0.0
    d = delta % (2.0 * math.pi) if side > 0.0 else -((-delta) % (2.0 * math.pi))
    return 0.0 if abs(d) > 1.5 * math.pi else d


def route_intent(
    own: LocalState,
    target_course: float,
    paced_course: float,
    speed: float,
    turn_limit: float | None,
    *,
    leg_course: float | None,
    cross_track: float,
    in_turn: bool,
    upcoming: tuple[float, float] | tuple[float, float, float] | None,
    wind: Wind | None,
    limits: AircraftLimits,
    turn_end: float | None = None,
    turn_side: float = 0.0,
) -> Intent | None:
    """The intent at ``own``'s time of validity of a leader flying its route, or None when
    it cannot tell (nothing is sent).

    ``target_course`` is what the route asks for now and ``paced_course`` what the leader
    commands on its way there, turning at ``turn_limit`` (the formation's air-heading rate
    limit, rad/s; None: it has no followers, turns as its autopilot does, and there is no
    rate to announce); ``speed`` its ground-speed command; ``leg_course`` the course of
    the leg it flies and ``cross_track`` its distance off it (m); ``in_turn``: it switched
    onto this leg and has not yet rolled out on it (its fly-by turn is under way, announced
    as starting now: the receiver keeps the start it was told before) and ``turn_end`` the
    course it ends on (default: the leg's; further on when the legs after it are too short
    to fly straight, ``RouteFollower.turn_end_course``), turning to ``turn_side`` (+1
    right, -1 left, 0: the short way; a U-turn through chords ends 180 deg away, where the
    short way says nothing); ``upcoming`` the route's next switch (distance to go, the
    course its turn ends on and, optionally, its side). A turn further ahead than the frame
    carries (``MAX_TURN_IN_S``) is not announced.
    """
    if turn_limit is None or not math.isfinite(turn_limit) or turn_limit <= 0.0:
        return None
    values = (own.x, own.y, own.course, own.ground_speed, target_course, paced_course, speed,
              cross_track)
    if leg_course is None or not all(math.isfinite(v) for v in values):
        return None
    t = own.t
    _, airspeed = air_targets(leg_course, speed, wind, limits)
    cmd_speed = airspeed if airspeed is not None else speed

    def end_heading(course: float) -> float:
        return air_targets(course, speed, wind, limits)[0]

    if in_turn:
        end = leg_course if turn_end is None or not math.isfinite(turn_end) else turn_end
        d = turn_to(end - paced_course, turn_side)
        if abs(d) > TURN_EPS:  # the fly-by turn onto this leg, under way
            rate = math.copysign(turn_limit, d)
            return Intent(t, rate, cmd_speed, AnnouncedTurn(t, rate, end_heading(end)))
    if abs(cross_track) > ON_LEG_M or abs(wrap_pi(target_course - paced_course)) > TURN_EPS:
        return None  # joining the leg: nothing it can foretell
    if upcoming is None:
        return Intent(t, 0.0, cmd_speed, None)
    dist, next_course = upcoming[0], upcoming[1]
    turn_in = dist / max(own.ground_speed, 1.0)
    d2 = turn_to(next_course - leg_course, upcoming[2] if len(upcoming) > 2 else 0.0)
    if turn_in > MAX_TURN_IN_S or abs(d2) <= TURN_EPS or not math.isfinite(turn_in):
        return Intent(t, 0.0, cmd_speed, None)
    rate = math.copysign(turn_limit, d2)
    return Intent(t, 0.0, cmd_speed, AnnouncedTurn(t + turn_in, rate, end_heading(next_course)))
