"""How fast a formation can turn: the leader's turn-rate limit that its followers can keep.

A formation turns as a rigid body about the leader's turn centre. With the leader at speed
``V`` turning at rate ``w`` (positive clockwise), a slot at ``(along, cross)`` in the
leader's frame moves at ``(V - w*cross, w*along)`` (forward, right): the slot on the inside
of the turn slows, the one outside speeds up, and every slot needs the bank
``atan(v_slot * w / g)``. A leader that turns faster than its outermost slot can fly, or
slower than its innermost slot can stay airborne, throws its followers out of formation
however good their guidance is. :func:`formation_turn_rate` finds the largest rate at which
every slot stays inside the airframe's speed range (less a margin left for correcting
errors) and inside a fraction of its bank limit, in both turn directions.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.spec import FormationSpec
from supervisor.model import AircraftLimits, G
from supervisor.wind import Wind

#: Airspeed (m/s) kept in reserve at either end of the airframe's range: a formation's slots
#: keep it through the leader's turns (:func:`formation_turn_rate`), a formation leader's
#: navigation keeps it in its own speed (``supervisor.app``), so that followers have speed
#: left to close up and to fly the outside of a turn.
SPEED_RESERVE = 3.0


def slot_speed_in_turn(speed: float, turn_rate: float, along: float, cross: float) -> float:
    """Ground speed (m/s) of the slot at ``(along, cross)`` with the leader at ``speed``
    turning at ``turn_rate`` (rad/s, positive clockwise)."""
    return math.hypot(speed - turn_rate * cross, turn_rate * along)


def formation_turn_rate(slots: Iterable[SlotGeometry], limits: AircraftLimits, speed: float,
                        *, speed_margin: float = SPEED_RESERVE, bank_fraction: float = 0.6,
                        max_swing: float = math.radians(20.0), steps: int = 400,
                        wind_speed: float = 0.0, directions: int = 24) -> float:
    """The largest leader turn rate (rad/s) every slot can fly at leader speed ``speed``.

    Each slot's speed must stay in ``[min_speed + speed_margin, max_speed - speed_margin]``
    (less margin for a leader within ``speed_margin / 0.75`` of an end of the range: three
    quarters of what is left; none, and no turn, for a leader at or beyond an end) and its
    bank under ``bank_fraction * max_bank``, turning either way, and its track may
    swing at most ``max_swing`` off the leader's course (a slot far behind a turning leader
    first moves out of the turn, sideways: ``atan(w*along / (V - w*cross))``); the leader's
    own bank limit caps the result. Rates are scanned upward in ``steps`` increments and the
    first violation ends the scan, so the answer is conservative to one increment. With no
    slots (a lone leader) the answer is the leader's bank-limited turn rate.

    In wind (``wind_speed`` m/s, from any direction) ``speed`` is the leader's airspeed and
    the answer the rate of its *air heading*, as a banked turn holds it. The formation,
    though, is rigid over the ground: its frame turns with the leader's ground course, which
    turns faster into the wind (by ``V_a / V_g`` with the wind dead ahead) and slower
    downwind, so at 8 m/s a 20 m/s leader's course turns 1.7 times its heading rate
    heading into the wind, and the slots' ground speeds and swing follow the ground rate.
    Each rate is therefore checked at ``directions`` headings relative to the wind: the
    slots' ground velocities from the leader's ground speed and course rate there, their
    airspeeds through the wind, their swing over the ground.
    """
    if not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f"speed {speed!r} m/s must be finite and > 0")
    if not 0.0 < bank_fraction <= 1.0:
        raise ValueError(f"bank_fraction {bank_fraction!r} is not in (0, 1]")
    if not (math.isfinite(wind_speed) and wind_speed >= 0.0):
        raise ValueError(f"wind_speed {wind_speed!r} m/s must be finite and >= 0")
    offsets = [(s.along, s.cross) for s in slots] + [(0.0, 0.0)]
    w_cap = limits.max_turn_rate(speed) * bank_fraction
    # A leader near an end of the speed range leaves its slots less than the full margin on
    # that side: they get three quarters of what there is (a leader at 18 m/s of a 15-28 m/s
    # airframe still turns, slowly, its inside slots keeping 2.25 m/s; at 15 m/s it cannot).
    lo = limits.min_speed + min(speed_margin, max(0.75 * (speed - limits.min_speed), 0.0))
    hi = limits.max_speed - min(speed_margin, max(0.75 * (limits.max_speed - speed), 0.0))
    tan_bank = math.tan(bank_fraction * limits.max_bank)
    if wind_speed > 0.0:
        if wind_speed >= speed:
            return 0.0
        return _turn_rate_in_wind(offsets, speed, wind_speed, w_cap, lo, hi, tan_bank,
                                  max_swing, steps, directions)
    best = 0.0
    for k in range(1, steps + 1):
        w = w_cap * k / steps
        for along, cross in offsets:
            for sign in (1.0, -1.0):
                v = slot_speed_in_turn(speed, sign * w, along, cross)
                fwd = speed - sign * w * cross
                swing = math.atan2(abs(w * along), fwd)
                if not lo <= v <= hi or v * w / G > tan_bank or swing > max_swing:
                    return best
        best = w
    return best


def _turn_rate_in_wind(offsets: list[tuple[float, float]], va: float, wind: float,
                       w_cap: float, lo: float, hi: float, tan_bank: float, max_swing: float,
                       steps: int, directions: int) -> float:
    """:func:`formation_turn_rate`'s scan with the wind blowing toward north (any direction
    will do: the air headings are scanned all round)."""
    cases = []
    for j in range(directions):
        psi = 2.0 * math.pi * j / directions
        ax, ay = va * math.sin(psi), va * math.cos(psi)
        gx, gy = ax, ay + wind
        vg = math.hypot(gx, gy)
        # course rate per unit heading rate: (a . g) / |g|^2
        ratio = (ax * gx + ay * gy) / (vg * vg)
        fx, fy = gx / vg, gy / vg  # the leader's ground track frame
        w_along, w_right = fy * wind, -fx * wind  # the wind in it (forward, right)
        cases.append((vg, ratio, w_along, w_right))
    best = 0.0
    for k in range(1, steps + 1):
        w = w_cap * k / steps
        for vg, ratio, w_along, w_right in cases:
            wg = w * ratio
            for along, cross in offsets:
                for sign in (1.0, -1.0):
                    fwd = vg - sign * wg * cross
                    side = sign * wg * along
                    airspeed = math.hypot(fwd - w_along, side - w_right)
                    swing = math.atan2(abs(side), fwd)
                    if (not lo <= airspeed <= hi or airspeed * w / G > tan_bank
                            or fwd <= 0.0 or swing > max_swing):
                        return best
        best = w
    return best


def leader_turn_limit(formation: FormationSpec, limits: AircraftLimits,
                      speed: float, wind_speed: float = 0.0) -> float | None:
    """:func:`formation_turn_rate` for the leader of ``formation`` at ``speed`` (its
    airspeed) in a wind of up to ``wind_speed`` from any side: the slots of all its
    followers; None when it has no follower to keep up (the leader turns as its autopilot
    does)."""
    slots = [formation.slot_geometry(d.name) for d in formation.followers()]
    return (formation_turn_rate(slots, limits, speed, wind_speed=wind_speed) if slots
            else None)


def course_rate_limit(heading_rate: float, course: float, airspeed: float,
                      wind: Wind | None) -> float:
    """The ground-course rate (rad/s) that an air-heading rate ``heading_rate`` gives on
    ``course`` at ``airspeed`` in ``wind``: what a leader steering its ground course (its
    navigation) may turn at to stay within an air-heading limit."""
    if wind is None:
        return heading_rate
    w_along, w_cross = wind.along_right(course)
    a_along = math.sqrt(max(airspeed * airspeed - w_cross * w_cross, 1e-6))
    vg = a_along + w_along
    if vg <= 0.5:
        return heading_rate
    # air velocity . ground velocity over |ground|^2, in the track frame: (a_along*vg)/vg^2
    return heading_rate * a_along / vg
