"""The leader's intent through the whole bench (issue 15): point-mass, a V of 3, one 90 deg
turn at 20 s, 0.1 s link. The leader's supervisor sends ``SUP_OwnIntent``, the radio
forwards it as ``RADIO_PeerIntent``, the followers pair it with the leader's states, use it,
and stop using it when it lies (``[leader] intent = "lie"``: the turn announced the other
way round)."""

from __future__ import annotations

import math

import pytest

from hil.bench import Bench
from hil.scenario import Leg, load_scenario
from supervisor.formation.intent import IntentTracker

TURN_AT_S = 12.0
DURATION_S = 42.0


def _fly(intent: str) -> tuple[dict[int, IntentTracker], dict[int, list[tuple]], float,
                              dict[int, dict[str, int]]]:
    """Each follower's tracker, its (t, slot error) samples, the smallest separation, and
    the supervisors' counters as the bench reports them."""
    sc = load_scenario("v3").with_(
        fdm="pointmass", duration_s=DURATION_S, start_error_m=0.0, join_s=0.0,
        legs=(Leg(45.0, TURN_AT_S), Leg(135.0, DURATION_S - TURN_AT_S)),
        leader_intent=intent)
    with Bench(sc) as bench:
        res = bench.run()
        trackers = {i: s.intents for i, s in bench.supervisors.items() if i != bench.leader_id}
    errors: dict[int, list[tuple]] = {i: [] for i in trackers}
    by_t: dict[float, list] = {}
    for s in res.samples:
        by_t.setdefault(round(s.t, 3), []).append(s)
        if s.aircraft in errors and not math.isnan(s.err_along):
            errors[s.aircraft].append((s.t, math.hypot(s.err_along, s.err_cross)))
    sep = min(math.dist((a.x, a.y, a.z), (b.x, b.y, b.z))
              for group in by_t.values() for k, a in enumerate(group) for b in group[k + 1:])
    return trackers, errors, sep, res.supervisor_counters


@pytest.fixture(scope="module")
def flights() -> dict[str, tuple]:
    return {mode: _fly(mode) for mode in ("off", "on", "lie")}


def _rms(samples: list[tuple], t0: float, t1: float) -> float:
    e = [x for t, x in samples if t0 <= t <= t1]
    return math.sqrt(sum(x * x for x in e) / len(e))


def test_an_honest_leader_is_heard_believed_and_helps(flights: dict[str, tuple]) -> None:
    trackers, errors, _, _ = flights["on"]
    _, off, _, _ = flights["off"]
    for i, tr in trackers.items():
        assert tr.counters["intent_pairs"] > 100  # 5 Hz for most of the flight
        assert tr.counters["intent_contradicted"] == 0
        turn = (TURN_AT_S, TURN_AT_S + 25.0)
        print(f"follower {i}: turn RMS {_rms(errors[i], *turn):.2f} m with intent, "
              f"{_rms(off[i], *turn):.2f} m without")
        assert _rms(errors[i], *turn) < 0.8 * _rms(off[i], *turn)


def test_no_intent_is_no_intent(flights: dict[str, tuple]) -> None:
    trackers, _, _, _ = flights["off"]
    for tr in trackers.values():
        assert tr.counters["intent_pairs"] == 0


def test_a_lying_leader_is_distrusted_and_costs_no_separation(
        flights: dict[str, tuple]) -> None:
    trackers, errors, sep, counters = flights["lie"]
    _, off, _, _ = flights["off"]
    print(f"lying leader: min separation {sep:.1f} m")
    assert sep > 20.0  # personal space
    for i, tr in trackers.items():
        assert tr.counters["intent_contradicted"] == 1  # distrusted for 60 s: once
        assert counters[i]["intent_contradicted"] == 1  # in the flight's metrics too
        # once it stopped believing (a few seconds into the turn), no worse than without
        late = (TURN_AT_S + 15.0, DURATION_S)
        print(f"follower {i}: after distrust RMS {_rms(errors[i], *late):.2f} m lied to, "
              f"{_rms(off[i], *late):.2f} m without intent")
        assert _rms(errors[i], *late) <= _rms(off[i], *late) + 0.2
