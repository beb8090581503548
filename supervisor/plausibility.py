"""Whether a peer's reported state is one a real aircraft could be in.

Peer states arrive over the radio without end-to-end protection: a corrupted or forged frame
decodes to values inside the DBC's ranges and would steer the formation. The checks here are
what physics allows between two states of the same airframe ``dt`` seconds apart, with
margins for GPS noise, the radio's quantisation and the wind:

* ground speed within the envelope: the airframe's top speed plus the strongest wind the
  supervisor believes in (``supervisor.wind``'s plausibility bound);
* position: no further from the previous state than the faster of the two reported speeds
  (plus a margin) could carry it in ``dt``, plus a fixed slack for GPS noise;
* climb: the altitude change within the climb and sink rates (with margin and slack);
* speed change and course change within what the airframe can do in ``dt``;
* time of validity strictly after the previous one (the caller checks "not in the future").

:func:`implausible` is pure: two states in, the kind of the first violated check (or None)
out. The state manager counts the kinds and decides what to do with the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from supervisor.model import AircraftLimits, LocalState, wrap_pi

#: The wind speed (m/s) above which ``supervisor.wind`` calls an estimate implausible.
MAX_WIND = 25.0

#: The kinds of :func:`implausible`, each counted as ``peer_<kind>`` by the state manager.
KINDS = ("implausible_speed", "out_of_order", "position_jump", "implausible_climb",
         "implausible_acceleration", "implausible_turn")


@dataclass(frozen=True, slots=True)
class Envelope:
    """The bounds a peer's successive states must respect (SI units).

    Build it with :meth:`for_limits` from the formation's common ``AircraftLimits``; the
    fields are public so a test or a bench can loosen one bound.
    """

    max_ground_speed: float
    speed_margin: float = 5.0  # m/s over the reported speeds (GPS speed noise, gusts)
    position_slack: float = 20.0  # m: GPS noise of two fixes, position/motion frame skew
    max_climb: float = 9.0  # m/s
    max_sink: float = 9.0  # m/s
    altitude_slack: float = 10.0  # m: GPS altitude noise and the frame's 0.2 m steps
    max_acceleration: float = 5.0  # m/s^2 of ground speed: half a g (thrust, a dive, a
    # 25 m/s wind seen from a turn at 0.2 rad/s)
    speed_slack: float = 3.0  # m/s
    max_course_rate: float = 1.5  # rad/s of ground course (air turn rate times wind)
    course_slack: float = math.radians(20.0)
    min_course_speed: float = 5.0  # m/s below which the course says nothing

    @classmethod
    def for_limits(cls, limits: AircraftLimits, max_wind: float = MAX_WIND) -> Envelope:
        """The envelope of airframes with ``limits`` in winds up to ``max_wind`` m/s.

        Climb and sink get three times the airframe's nominal rates (a pull-up, a dive); the
        course rate three times the coordinated turn rate at the minimum speed, because in a
        wind the ground course turns faster than the air heading on the downwind side."""
        return cls(max_ground_speed=limits.max_speed + max_wind,
                   max_climb=3.0 * limits.max_climb_rate, max_sink=3.0 * limits.max_sink_rate,
                   max_course_rate=3.0 * limits.max_turn_rate(limits.min_speed))


def implausible(prev: LocalState | None, new: LocalState, env: Envelope) -> str | None:
    """The first check ``new`` fails after ``prev`` (a kind of :data:`KINDS`), or None.

    ``prev`` is the peer's last trusted state, or None when there is none: then only the
    envelope of ``new`` on its own is checked. Both are in the same local frame; ``z`` is
    the altitude and ``t`` the time of validity."""
    if not new.ground_speed <= env.max_ground_speed:
        return "implausible_speed"
    if prev is None:
        return None
    dt = new.t - prev.t
    if not dt > 0.0:
        return "out_of_order"
    reach = (max(prev.ground_speed, new.ground_speed) + env.speed_margin) * dt
    if math.hypot(new.x - prev.x, new.y - prev.y) > reach + env.position_slack:
        return "position_jump"
    climb = new.z - prev.z
    if climb > env.max_climb * dt + env.altitude_slack or \
            -climb > env.max_sink * dt + env.altitude_slack:
        return "implausible_climb"
    if abs(new.ground_speed - prev.ground_speed) > env.max_acceleration * dt + env.speed_slack:
        return "implausible_acceleration"
    if (min(prev.ground_speed, new.ground_speed) >= env.min_course_speed
            and abs(wrap_pi(new.course - prev.course))
            > env.max_course_rate * dt + env.course_slack):
        return "implausible_turn"
    return None
