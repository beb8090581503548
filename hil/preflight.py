"""Checks before a flight: can the bench fly this scenario at all?

:func:`parse_scenario <hil.scenario.parse_scenario>` checks each value on its own;
:func:`check_flyable` checks what needs the formation built: that the formation is valid
(:mod:`supervisor.formation.spec` validation, through :func:`hil.bench.build_formation`),
that it passes the formation safety checks (:func:`check_formation`, the single hook where
the bench validates a formation before flight), and that every leader leg is flown at a
speed the formation can turn at. Each problem is one line naming the file and the key, as
a :class:`ScenarioError`.
"""

from __future__ import annotations

import math

from hil.errors import UnsafeScenario
from hil.scenario import Scenario
from supervisor.errors import FormationError, ScenarioError
from supervisor.formation.margins import Conditions, check_margins
from supervisor.formation.spec import FormationSpec
from supervisor.model import AircraftLimits


def flight_conditions(sc: Scenario) -> Conditions:
    """The link, wind and GPS error ``sc`` flies in, as the formation margins take them:
    the strongest wind of its schedule plus its gusts, and the worst GPS error of its
    faults (white noise as is; a bias counts half, as the margins take two sigma; a random
    walk as its spread after a minute)."""
    winds = [math.hypot(sc.wind_ned[0], sc.wind_ned[1])]
    winds += [math.hypot(c.north, c.east) for c in sc.wind_changes]
    gps = 0.0
    for f in sc.faults:
        if f.kind == "gps_noise":
            gps = max(gps, f.value)
        elif f.kind == "gps_error":
            bias = (math.hypot(f.bias_north_m or 0.0, f.bias_east_m or 0.0)
                    if f.bias_north_m is not None or f.bias_east_m is not None else f.bias_m)
            gps = max(gps, f.noise + 0.5 * bias + f.random_walk * math.sqrt(60.0))
    return Conditions(latency_s=sc.latency_s, jitter_s=sc.jitter_s, rate_hz=sc.radio_hz,
                      wind_mps=max(winds) + sc.gust_speed, gps_sigma_m=gps)


def check_formation(sc: Scenario, formation: FormationSpec) -> list[str]:
    """Problems (``key: why``) that make ``formation`` unfit to fly in ``sc``.

    This is the one place where the bench vets a formation before flight: a leader, and the
    formation safety margins in the scenario's conditions
    (:func:`supervisor.formation.margins.check_margins`, what ``supervisor formation check``
    refuses, the bench refuses too).
    """
    problems = []
    if formation.leader() is None and not sc.virtual_leader:
        problems.append("formation: the bench needs a formation with a leader, or "
                        "virtual_leader = true (its legs become the virtual leader's mission)")
        return problems
    key = "formation.file" if sc.formation_file is not None else "formation.spacing"
    report = check_margins(formation, flight_conditions(sc))
    for pair in report.refused:
        problems.append(f"{key}: refused in this scenario's link, wind and GPS error: "
                        + pair.explain(report.errors[pair.a], report.errors[pair.b],
                                       report.age_margin))
    return problems


def check_flyable(sc: Scenario, limits: AircraftLimits | None = None) -> None:
    """Raise :class:`ScenarioError` (one line per problem) if the bench cannot fly ``sc``."""
    from hil.bench import build_formation, leader_mission, leg_turn_limits

    limits = limits or AircraftLimits()
    key = "formation.file" if sc.formation_file is not None else "formation"
    try:
        formation = build_formation(sc)
    except (FormationError, ValueError) as exc:
        why = " ".join(str(exc).split())
        raise ScenarioError(f"{sc.source}: {key}: the formation does not validate: {why}") \
            from exc
    problems = check_formation(sc, formation)
    if sc.virtual_leader:
        try:
            leader_mission(sc)
        except ScenarioError as exc:
            problems.append(str(exc).removeprefix(f"{sc.source}: "))
    if not problems and sc.leader_turn == "formation":
        rates = leg_turn_limits(sc, formation, limits)
        flyable = _turnable_speeds(formation, limits)
        for i, (leg, w) in enumerate(zip(sc.legs, rates, strict=True)):
            if w is not None and not w > 0.0:
                problems.append(
                    f"leader.legs[{i}].speed: at {leg.speed or sc.speed:g} m/s the formation "
                    f"cannot turn at all (a slot leaves the speed range "
                    f"{limits.min_speed:g}-{limits.max_speed:g} m/s less its margin); it can "
                    f"turn at {flyable}")
    if problems:
        raise UnsafeScenario("\n".join(f"{sc.source}: {p}" for p in problems))


def _turnable_speeds(formation: FormationSpec, limits: AircraftLimits) -> str:
    """The leader speeds (m/s, in 0.5 m/s steps) at which ``formation`` can turn, as text."""
    from supervisor.formation.turns import leader_turn_limit

    ok = [v / 2.0 for v in range(math.ceil(2 * limits.min_speed),
                                 math.floor(2 * limits.max_speed) + 1)
          if (leader_turn_limit(formation, limits, v / 2.0) or 1.0) > 0.0]
    if not ok:
        return "no speed"
    return f"{ok[0]:g}-{ok[-1]:g} m/s"
