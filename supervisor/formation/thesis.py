"""The thesis's formation algorithm (Chapter 7, Appendix B), kept as the baseline.

As written in ``uav_position::get_uav_command``: the follower flies the leader's *reported*
heading plus an approach offset, the leader's reported altitude plus its altitude offset, and
the leader's reported speed. The offset is zero when the follower is on the correct side of
the leader and at an accepted distance (maintain mode), else plus or minus the configured
steering factor (synchronization mode). The side comes from the leader's last two reported
positions and Equation 7.1.

Corrected only where the geometry was plainly wrong: Equation 7.1 is evaluated in the local
East-North-Up frame instead of on ECEF x/y (which mirrors left and right south of the
equator and is only approximately planar anywhere). Nothing else is improved on purpose:
there is no dead-reckoning, no speed control, no turn anticipation. This is what the
``predictive`` algorithm is measured against.

Reading of the parts the listing does not print (``get_aproach_angle``), from §4.3, §4.4 and
Chapter 7:

* offset magnitude = ``|steering_factor|`` x ``steering_unit`` (1 degree: the listing adds
  the factor, 4 or -4, straight to a heading in degrees); its sign in the listing tells the
  side, which our :class:`SlotGeometry` carries in ``cross`` instead;
* wrong side -> turn toward the correct side: a heading smaller than the leader's to reach
  his left, greater to reach his right;
* correct side but farther than ``distance_max`` -> turn toward the leader;
* closer than ``distance_min`` -> the leader's heading unchanged: the thesis leaves this case
  to collision avoidance (§4.4; Figure 8.3 books it as "same heading below the minimum");
* line astern (``cross == 0``): the thesis notes Equation 7.1 is never exactly 0 and that a
  "special stabilization mechanism" is needed. We steer back to the leader's track with a
  fixed ``line_offset`` when farther than ``line_deadband`` from it.

The mode is maintain when the offset is zero and the distance is in the accepted range,
synchronization otherwise; unattended until two leader positions are known (the module
"waits until all the necessary data is received").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from supervisor.formation.base import (
    FormationController,
    FormationOutput,
    clamp,
    no_targets,
    require,
    slot_errors,
    slot_is_finite,
)
from supervisor.formation.geometry import SlotGeometry
from supervisor.model import AircraftLimits, LocalState, Mode, Module, Proposal, wrap_2pi
from supervisor.wind import Wind, ground_speed_bounds

LEFT, RIGHT = "left", "right"


@dataclass(frozen=True, slots=True)
class ThesisParams:
    """Parameters of the thesis algorithm that the thesis leaves implicit.

    ``steering_unit`` (rad): one unit of the slot's steering factor (1 degree).
    ``line_offset`` (rad): heading offset used to steer back to a line-astern track.
    ``line_deadband`` (m): distance from the leader's track accepted as "on the line".
    ``stale_after_s`` (s): only for reporting ``leader_stale``; the thesis ignores data age.
    """

    steering_unit: float = math.radians(1.0)
    line_offset: float = math.radians(4.0)
    line_deadband: float = 3.0
    stale_after_s: float = 2.0

    def __post_init__(self) -> None:
        require(0.0 < self.steering_unit <= math.radians(10.0),
                f"steering_unit {self.steering_unit!r} rad is not in (0, 10 deg]")
        require(0.0 <= self.line_offset <= math.radians(45.0),
                f"line_offset {self.line_offset!r} rad is not in [0, 45 deg]")
        require(self.line_deadband >= 0.0, f"line_deadband {self.line_deadband!r} m is < 0")
        require(self.stale_after_s > 0.0, f"stale_after_s {self.stale_after_s!r} s is <= 0")


def orientation(a: LocalState, b: LocalState, c: LocalState) -> float:
    """Equation 7.1: > 0 when ``c`` is left of the line from ``a`` to ``b``, < 0 right.

    Evaluated on local ENU x (east) / y (north), so "left" is counter-clockwise seen from
    above, as the thesis intends.
    """
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)


class ThesisController(FormationController):
    """The thesis algorithm: leader's heading +/- a fixed offset when out of place."""

    name = "thesis"

    def __init__(self, limits: AircraftLimits, params: ThesisParams | None = None) -> None:
        super().__init__(limits)
        self.params = params or ThesisParams()
        self._prev: LocalState | None = None
        self._cur: LocalState | None = None

    def reset(self) -> None:
        self._prev = self._cur = None

    def _remember(self, leader: LocalState) -> None:
        """Keep the leader's previous and current report (strictly newer times only)."""
        if self._cur is None or leader.t > self._cur.t:
            self._prev, self._cur = self._cur, leader

    def approach_offset(self, own: LocalState, slot: SlotGeometry) -> tuple[float, str, bool]:
        """The heading offset (rad), the reason, and whether the distance is accepted."""
        assert self._prev is not None and self._cur is not None
        a, b = self._prev, self._cur
        det = orientation(a, b, own)
        side = LEFT if det > 0 else RIGHT  # as get_orientation: 0 counts as right
        dist = math.dist((own.x, own.y, own.z), (b.x, b.y, b.z))
        in_range = slot.distance_min <= dist <= slot.distance_max
        too_far = dist > slot.distance_max
        p = self.params
        if slot.cross == 0.0:  # line astern
            track = math.hypot(b.x - a.x, b.y - a.y)
            lateral = abs(det) / track if track > 0.0 else 0.0
            if lateral <= p.line_deadband:
                return 0.0, f"on the leader's track ({lateral:.1f} m)", in_range
            off = -p.line_offset if side == RIGHT else p.line_offset
            return off, f"{side} of the leader's track by {lateral:.1f} m", in_range
        want = RIGHT if slot.cross > 0.0 else LEFT
        mag = abs(slot.steering_factor) * p.steering_unit
        sign = 1.0 if want == RIGHT else -1.0  # +: turn right
        if side != want:
            return sign * mag, f"on the {side}, slot on the {want}", in_range
        if too_far:
            return -sign * mag, f"{dist:.0f} m > {slot.distance_max:.0f} m", in_range
        if not in_range:
            return 0.0, f"{dist:.0f} m < {slot.distance_min:.0f} m: collision avoidance", False
        return 0.0, f"{side} side, {dist:.0f} m in range", True

    def update(self, own: LocalState, leader: LocalState | None, slot: SlotGeometry,
               now: float, *, wind: Wind | None = None) -> FormationOutput:
        if leader is None:
            return no_targets(Mode.UNATTENDED, "no leader data")
        if not (leader.is_finite() and own.is_finite() and slot_is_finite(slot)
                and math.isfinite(now)):
            return no_targets(Mode.UNATTENDED, "non-finite input ignored")
        self._remember(leader)
        cur = self._cur
        assert cur is not None
        age = now - cur.t
        stale = age > self.params.stale_after_s
        errors = slot_errors(own, cur, slot)
        if self._prev is None:
            return no_targets(Mode.UNATTENDED, "waiting for the leader's second position",
                              age=age, stale=stale, errors=errors)
        offset, why, in_range = self.approach_offset(own, slot)
        mode = Mode.MAINTAIN if offset == 0.0 and in_range else Mode.SYNCHRONIZATION
        heading = wrap_2pi(cur.course + offset)
        lo, hi = ground_speed_bounds(heading, wind, self.limits)
        proposal = Proposal(
            Module.FORMATION,
            heading=heading,
            altitude=cur.z + slot.up,
            speed=clamp(cur.ground_speed, lo, hi),
            urgency=0.5,
            mode=mode,
            reason=f"thesis: {why}",
        )
        return FormationOutput(proposal, *errors, age, stale, 0.0)
