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


def slot_speed_in_turn(speed: float, turn_rate: float, along: float, cross: float) -> float:
    """Ground speed (m/s) of the slot at ``(along, cross)`` with the leader at ``speed``
    turning at ``turn_rate`` (rad/s, positive clockwise)."""
    return math.hypot(speed - turn_rate * cross, turn_rate * along)


def formation_turn_rate(slots: Iterable[SlotGeometry], limits: AircraftLimits, speed: float,
                        *, speed_margin: float = 3.0, bank_fraction: float = 0.6,
                        max_swing: float = math.radians(20.0), steps: int = 400) -> float:
    """The largest leader turn rate (rad/s) every slot can fly at leader speed ``speed``.

    Each slot's speed must stay in ``[min_speed + speed_margin, max_speed - speed_margin]``
    and its bank under ``bank_fraction * max_bank``, turning either way, and its track may
    swing at most ``max_swing`` off the leader's course (a slot far behind a turning leader
    first moves out of the turn, sideways: ``atan(w*along / (V - w*cross))``); the leader's
    own bank limit caps the result. Rates are scanned upward in ``steps`` increments and the
    first violation ends the scan, so the answer is conservative to one increment. With no
    slots (a lone leader) the answer is the leader's bank-limited turn rate.
    """
    if not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f"speed {speed!r} m/s must be finite and > 0")
    if not 0.0 < bank_fraction <= 1.0:
        raise ValueError(f"bank_fraction {bank_fraction!r} is not in (0, 1]")
    offsets = [(s.along, s.cross) for s in slots] + [(0.0, 0.0)]
    w_cap = limits.max_turn_rate(speed) * bank_fraction
    # never ask for more than level flight at ``speed`` itself needs
    lo = min(limits.min_speed + speed_margin, speed)
    hi = max(limits.max_speed - speed_margin, speed)
    tan_bank = math.tan(bank_fraction * limits.max_bank)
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


def leader_turn_limit(formation: FormationSpec, limits: AircraftLimits,
                      speed: float) -> float | None:
    """:func:`formation_turn_rate` for the leader of ``formation`` at ``speed``: the slots of
    all its followers; None when it has no follower to keep up (the leader turns as its
    autopilot does)."""
    slots = [formation.slot_geometry(d.name) for d in formation.followers()]
    return formation_turn_rate(slots, limits, speed) if slots else None
