"""Leader succession on the bench (pointmass, lock-step): one formation, always.

A 20 s total radio blackout in a turn used to leave three formations flying on (both
followers elected themselves in the same tick and nobody merged back); the leader's radio
silenced for good must give exactly one successor leading the others.
"""

from __future__ import annotations

import math
from typing import Any

from hil.bench import Bench, BenchResult
from hil.scenario import parse_scenario

BLACKOUT = (30.0, 50.0)  # s: the leader turns at 35 s, inside it


def _scenario(duration_s: float, faults: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "name": "succession", "duration_s": duration_s, "seed": 3, "algorithm": "predictive",
        "join_s": 20.0, "fdm": "pointmass",
        "formation": {"template": "v", "count": 3, "spacing": 40.0, "personal_space": 20.0,
                      "emergency_space": 10.0},
        "start": {"lat": 45.27, "lon": 27.96, "alt": 300.0, "heading_deg": 45.0,
                  "speed": 20.0, "start_error_m": 20.0},
        "leader": {"legs": [{"heading_deg": 45.0, "duration_s": 35.0},
                            {"heading_deg": 135.0, "duration_s": 200.0}]},
        "link": {"latency_s": 0.1, "jitter_s": 0.05, "rate_hz": 5.0},
        "faults": faults,
    }


Seen = dict[float, tuple[dict[int, int | None], dict[int, str]]]


def _fly_watching(sc: dict[str, Any]) -> tuple[BenchResult, Seen, dict[int, dict[str, int]]]:
    """Fly ``sc``; every second, who each supervisor follows and its role."""
    with Bench(parse_scenario(sc, "<test_rules_succession_bench>")) as bench:
        samples: list[Any] = []
        seen: Seen = {}
        for k in range(bench.steps + 1):
            bench.step(k, samples)
            if k % 10 == 0:
                seen[round(bench.t, 1)] = (
                    {i: s.leader_id for i, s in bench.supervisors.items()},
                    {i: s.role for i, s in bench.supervisors.items()})
        counters = {i: dict(s.counters) for i, s in bench.supervisors.items()}
        return bench.result(samples, 0.0), seen, counters


def _one_formation(leaders: dict[int, int | None], roles: dict[int, str]) -> bool:
    return len(set(leaders.values())) == 1 and list(roles.values()).count("leader") == 1


def test_blackout_in_a_turn_merges_back_into_one_formation() -> None:
    sc = _scenario(95.0, [{"kind": "blackout", "at_s": BLACKOUT[0], "until_s": BLACKOUT[1]}])
    res, seen, counters = _fly_watching(sc)
    # during the blackout the successors elect themselves, one rank grace apart
    split = seen[BLACKOUT[1]]
    assert list(split[1].values()).count("leader") == 3, split
    # after the link returns: one leader (the best-ranked, the original) within 30 s, and
    # it stays so to the end
    merged = [t for t, (lead, roles) in seen.items()
              if t >= BLACKOUT[1] and _one_formation(lead, roles)]
    assert merged and merged[0] <= BLACKOUT[1] + 30.0, seen
    after = [v for t, v in seen.items() if t >= merged[0]]
    assert all(_one_formation(*v) for v in after)
    assert set(after[-1][0].values()) == {res.leader_id}
    # each successor took the lead once and gave it back once
    for i, c in counters.items():
        if i != res.leader_id:
            assert c.get("leader_elections") == 1 and c.get("leader_yields") == 1, (i, c)
    # and flies back into its slot (the one that held the old heading through the turn is
    # some 200 m out when the link returns)
    late = [s for s in res.samples if s.aircraft != res.leader_id and s.t >= 90.0]
    assert late and all(math.hypot(s.err_along, s.err_cross) < 10.0 for s in late)


def test_leader_silenced_for_good_one_successor_leads_the_rest() -> None:
    sc = _scenario(60.0, [{"kind": "leader_lost", "at_s": 25.0}])
    res, seen, counters = _fly_watching(sc)
    successors = [i for i in res.names if i != res.leader_id]
    final_leaders = {seen[60.0][0][i] for i in successors}
    assert len(final_leaders) == 1, seen[60.0]
    (new,) = final_leaders
    assert new in successors
    # once chosen, nobody else among the successors ever leads
    for lead, roles in seen.values():
        assert [i for i in successors if roles[i] == "leader"] in ([], [new]), (lead, roles)
    others = [i for i in successors if i != new]
    assert all(counters[i].get("leader_elections", 0) == 0 for i in others)
    assert all(counters[i].get("leader_changes", 0) == 1 for i in others)
    # the formation re-forms on it (by 55 s: the new leader keeps clear of a follower
    # rejoining on a collision course with it instead of counting on it to give way, and
    # the follower's rejoin takes some 5 s longer)
    late = [s for s in res.samples if s.aircraft in others and s.t >= 55.0]
    assert late and all(math.hypot(s.err_along, s.err_cross) < 10.0 for s in late)
