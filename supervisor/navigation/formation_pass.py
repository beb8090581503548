"""A formation's figures for pattern planning: how tightly it turns, what it sees per pass.

Ties the formation's turn-rate limit (:mod:`supervisor.formation.turns`) and its slots to
the survey's :class:`~supervisor.navigation.survey.FormationSweep`.
"""

from __future__ import annotations

import math

from supervisor.formation.spec import FormationSpec
from supervisor.formation.turns import SPEED_RESERVE, leader_turn_limit
from supervisor.model import AircraftLimits
from supervisor.navigation.survey import FormationSweep, formation_sweep


def pattern_speed(limits: AircraftLimits) -> float:
    """The leader's airspeed (m/s) for patterns: the middle of the band its slots keep
    (:data:`SPEED_RESERVE` inside either end), where the formation turns fastest."""
    return 0.5 * (limits.min_speed + limits.max_speed)


def formation_turn_radius(formation: FormationSpec | None, limits: AircraftLimits,
                          speed: float, wind_speed: float = 0.0) -> float:
    """The leader's turn radius (m) at the formation's turn-rate limit at ``speed``; in
    wind the ground speed downwind, ``speed + wind_speed``, sets it. Without a formation
    (or followers) the airframe's own bank-limited radius."""
    w = leader_turn_limit(formation, limits, speed, wind_speed) if formation else None
    if w is None:
        w = limits.max_turn_rate(speed)
    if w <= 0.0:
        return math.inf
    return (speed + max(wind_speed, 0.0)) / w


def sweep_of(formation: FormationSpec | None, limits: AircraftLimits, speed: float,
             footprint: float, wind_speed: float = 0.0) -> FormationSweep:
    """The :class:`FormationSweep` of ``formation`` (None: a single aircraft) with a
    sensor seeing ``footprint`` metres across."""
    cross = ([formation.slot_geometry(d.name).cross for d in formation.followers()]
             if formation else [])
    return formation_sweep(cross, footprint,
                           formation_turn_radius(formation, limits, speed, wind_speed))


def slot_spacing_for(footprint: float, side_overlap: float, kind: str = "v") -> float:
    """The spacing (m) of a template ``kind`` whose slots sit one footprint less the overlap
    apart across the track: along the 45 degree wing line of a V, echelon, box or finger, or
    abeam in a line abreast."""
    across = footprint * (1.0 - side_overlap)
    return across if kind == "line_abreast" else across / math.cos(math.radians(45.0))


__all__ = ["SPEED_RESERVE", "formation_turn_radius", "pattern_speed", "slot_spacing_for",
           "sweep_of"]
