"""The bench's autopilot faults exercise the supervisor's failsafes (pointmass, lock-step):
a draining battery sends a follower home, a lost GPS fix stops its commands."""

from __future__ import annotations

from typing import Any

from hil.bench import Bench
from hil.scenario import parse_scenario


def _scenario(faults: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "name": "faults", "duration_s": 24.0, "seed": 4, "algorithm": "predictive",
        "join_s": 5.0, "fdm": "pointmass",
        "formation": {"template": "v", "count": 3, "spacing": 40.0, "personal_space": 20.0,
                      "emergency_space": 10.0},
        "start": {"lat": 45.27, "lon": 27.96, "alt": 300.0, "heading_deg": 45.0,
                  "speed": 20.0, "start_error_m": 5.0},
        "leader": {"legs": [{"heading_deg": 45.0, "duration_s": 24.0}]},
        "faults": faults,
    }


def test_battery_drain_and_gps_fix_loss_trigger_the_supervisors_failsafes() -> None:
    sc = parse_scenario(_scenario([
        {"kind": "battery_drain", "at_s": 6.0, "aircraft": 1, "value": 10.0},
        {"kind": "gps_fix_loss", "at_s": 8.0, "until_s": 16.0, "aircraft": 2},
    ]), "<test_bench_faults>")
    seen: dict[int, set[str]] = {1: set(), 2: set()}
    actions: dict[int, set[str]] = {1: set(), 2: set()}
    fix_lost: list[tuple[float, bool]] = []
    with Bench(sc) as bench:
        samples: list[Any] = []
        for k in range(bench.steps + 1):
            bench.step(k, samples)
            for i in (1, 2):
                r = bench.supervisors[i].last
                if r is not None and bench.t > 5.0:
                    seen[i] |= r.faults
                    if r.decision is not None:
                        actions[i].add(r.decision.action)
            r2 = bench.supervisors[2].last
            if r2 is not None:
                fix_lost.append((bench.t, "telemetry_stale" in r2.faults))
        no_fix = bench.supervisors[2].state.counters["telemetry_no_fix"]
    # aircraft 1: 10 %/s from 6 s takes the flight model's ~100 % below 20 % by ~14 s
    assert "low_battery" in seen[1] and "return_home" in actions[1]
    # aircraft 2: samples without a fix are not used: its telemetry goes stale, it stops
    # commanding (the autopilot flies on), and recovers when the fix is back
    assert no_fix > 0 and "telemetry_stale" in seen[2]
    assert not any(stale for t, stale in fix_lost if t < 8.0 or t > 18.0)
    assert any(stale for t, stale in fix_lost if 10.0 < t < 16.0)
    assert "low_battery" not in seen[2]
