"""Fly the shipped 1 km2 survey (``hil/scenarios/survey_v3.toml``) on the point-mass bench
and print the coverage, the time to cover it beside the planner's figures for the
formation and for one aircraft (and 1/N of it), and the separations.

About 18 minutes of simulated flight (several minutes of wall time): run by hand,
``PYTHONPATH=. python benchmarks/bench_survey.py [scenario]``.
"""

from __future__ import annotations

import sys
import time

from hil.bench import Bench
from hil.metrics import compute_metrics
from hil.scenario import load_scenario
from supervisor.errors import MissionError
from supervisor.formation.templates import make_formation
from supervisor.model import AircraftLimits
from supervisor.navigation.area import load_area
from supervisor.navigation.formation_pass import pattern_speed, sweep_of
from supervisor.navigation.survey import plan_survey


def main(name: str = "survey_v3") -> int:
    """Fly ``name`` and print its survey figures."""
    sc = load_scenario(name)
    assert sc.area_file is not None and sc.swath_m is not None
    limits = AircraftLimits()
    speed = pattern_speed(limits)
    area = load_area(sc.area_file)
    poly = area.local_polygon()
    assert sc.formation_kind is not None
    formation = make_formation(sc.formation_kind, sc.count, sc.spacing)
    sweep = sweep_of(formation, limits, speed, sc.swath_m)
    try:  # as the mission was planned: skipping lanes, else with bulb turns
        plan = plan_survey(poly, sweep)
    except MissionError:
        plan = plan_survey(poly, sweep, turns="bulb")
    single = plan_survey(poly, sweep_of(None, limits, speed, sc.swath_m))
    overhead = (plan.length() - plan.lane_length()) / speed
    t0 = time.perf_counter()
    with Bench(sc) as bench:
        res = bench.run()
    m = compute_metrics(res)
    mm = m["mission"]
    n = sc.count
    t1 = single.length() / speed
    print(f"scenario {sc.name}: {n} aircraft, wall {time.perf_counter() - t0:.0f} s")
    print(f"coverage {mm['coverage_percent']:.2f} % (target 98 %), time to cover "
          f"{mm['time_to_cover_s']} s")
    print(f"planned: formation route {plan.length() / speed:.0f} s ({plan.turns} turns); one "
          f"aircraft {t1:.0f} s, 1/{n} of it {t1 / n:.0f} s, plus the formation's turns, "
          f"transits and lead-ins {overhead:.0f} s: {t1 / n + overhead:.0f} s")
    print(f"min separation while covering {mm.get('min_separation_while_covering_m')} m; "
          f"whole flight {m['min_separation_m']:.1f} m; personal space {sc.personal_space:g} m")
    for k, a in mm["aircraft"].items():
        print(f"  {k}: modes {' > '.join(a['modes'])}; fence breaches "
              f"{a.get('geofence_breaches')}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
