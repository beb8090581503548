"""Issue 12 item 5 on the in-process bench (point-mass aircraft, v3): a follower told to
"loiter here" over its CAN ground radio (a scenario's ``[[operator]]`` event) leaves its
slot and circles the point where it was for 60 s (never further from it than the loiter
radius and a margin), while the leader and the other follower fly on in formation; on RESUME
it goes back to its slot (about 940 m behind it by then: at 28 m/s against the leader's 20
it is back in maintain by ~150 s).

The entry from the centre overshoots the circle (the loiter guidance's, the same as the
failsafe loiter's, which also starts where the aircraft is): about 40 m on an 80 m circle,
for the first 15 s; after that the aircraft stays on the circle.
"""

from __future__ import annotations

import itertools
import math

import pytest

from hil.bench import CONTROL_DT, Bench, Sample
from hil.scenario import OperatorEvent, load_scenario
from supervisor.model import Mode, Module
from supervisor.navigation.guidance import clamp_speed, loiter_radius

LOITER_AT = 70.0  # the followers have joined by join_s = 60 s
RESUME_AT = LOITER_AT + 60.0
END = 300.0
ENTRY_S = 15.0  # the way out from the centre onto the circle
ENTRY_MARGIN_M = 50.0  # the overshoot on the way out (measured: 39 m)
MARGIN_M = 15.0  # either side of the flown radius once on the circle (measured: 8 m)


def slot_error(samples: list[Sample], aircraft: int, t0: float, t1: float) -> float:
    """The largest total slot error (m) of ``aircraft`` in ``[t0, t1]``."""
    return max(math.sqrt(s.err_along ** 2 + s.err_cross ** 2) for s in samples
               if s.aircraft == aircraft and t0 <= s.t <= t1 and s.err_along is not None
               and s.err_cross is not None)


@pytest.fixture(scope="module")
def flight() -> tuple[Bench, list[Sample], int, tuple[float, float], float]:
    # the operator's commands come as a scenario's [[operator]] events: over each
    # aircraft's CAN ground radio, three times with one sequence number
    follower = 1
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=END, operator=(
        OperatorEvent(LOITER_AT, "loiter-here", aircraft=follower),
        OperatorEvent(RESUME_AT, "resume", aircraft=follower)))
    with Bench(sc) as bench:
        assert follower != bench.leader_id and follower in bench.supervisors
        sup = bench.supervisors[follower]
        samples: list[Sample] = []
        centre: tuple[float, float] | None = None
        for k in range(bench.steps + 1):
            t = k * CONTROL_DT
            bench.step(k, samples)
            if centre is None and sup._op_loiter is not None:
                centre = sup._op_loiter[1:3]
                here = next(s for s in reversed(samples) if s.aircraft == follower)
                assert math.hypot(here.x - centre[0], here.y - centre[1]) < 5.0
            if LOITER_AT + 1.0 <= t < RESUME_AT:
                r = sup.last
                assert r is not None and r.decision.action == "loiter_here", (t, r)
                assert "operator: loiter here" in r.decision.reason
        radius, _ = sup._loiter_spec()
        lim = sup.config.limits
        flown = loiter_radius(radius, clamp_speed(lim.cruise_speed, lim), lim)
        assert centre is not None
        return bench, samples, follower, centre, flown


def test_a_follower_told_to_loiter_circles_where_it_was(flight: tuple) -> None:
    _, samples, follower, (cx, cy), flown = flight
    track = [s for s in samples if s.aircraft == follower
             and LOITER_AT + 0.5 <= s.t < RESUME_AT]
    dist = [math.hypot(s.x - cx, s.y - cy) for s in track]
    assert max(dist) < flown + ENTRY_MARGIN_M, (max(dist), flown)
    # circling, not parked and not drifting: after the way out it stays on the circle
    late = [d for s, d in zip(track, dist, strict=True) if s.t >= LOITER_AT + ENTRY_S]
    assert flown - MARGIN_M < min(late) <= max(late) < flown + MARGIN_M, (
        min(late), max(late), flown)
    bearings = [math.atan2(s.x - cx, s.y - cy) for s in track if s.t >= LOITER_AT + 20.0]
    turned = abs(sum(math.remainder(b - a, math.tau) for a, b in itertools.pairwise(bearings)))
    assert turned > math.tau, turned  # round it one way, at least once in 40 s
    assert {s.module for s in track if s.t >= LOITER_AT + 1.0} == {Module.NAVIGATION.value}


def test_the_rest_of_the_formation_flies_on(flight: tuple) -> None:
    bench, samples, follower, _, _ = flight
    other = next(i for i in bench.supervisors if i not in (follower, bench.leader_id))
    assert slot_error(samples, other, LOITER_AT, RESUME_AT) < 10.0
    assert bench.supervisors[other]._op_loiter is None


def test_resume_sends_it_back_to_its_slot(flight: tuple) -> None:
    bench, samples, follower, _, _ = flight
    at_resume = slot_error(samples, follower, RESUME_AT, RESUME_AT + 1.0)
    at_end = slot_error(samples, follower, END - 5.0, END)
    print(f"slot error at resume {at_resume:.0f} m, at the end {at_end:.0f} m")
    assert at_resume > 300.0  # it had left its slot
    assert at_end < 5.0
    sup = bench.supervisors[follower]
    assert sup._op_loiter is None and sup.last is not None
    assert sup.last.module is Module.FORMATION and sup.last.mode is Mode.MAINTAIN
