"""Bench metrics on hand-made runs: turns relative to the leader's own, splits count as
losses, slot error for every follower's time, minimum separation after the join."""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import pytest

from hil.bench import BenchResult, Sample, build_formation, slot_error
from hil.metrics import compute_metrics, formation_at, summary_table, turn_times
from hil.scenario import load_scenario

DT = 0.1
SC = load_scenario("v3").with_(duration_s=120.0, join_s=10.0)
FORMATION = build_formation(SC)
NAMES = {d.aircraft_id: d.name for d in FORMATION.drones}
SLOTS = {d.aircraft_id: FORMATION.slot_geometry(d.name) for d in FORMATION.followers()}

# who each aircraft follows at t (None: its supervisor is dead)
Beliefs = Callable[[float, int], int | None]
# an offset (east, north) m added to an aircraft's slot position at t
Offsets = Callable[[float, int], tuple[float, float]]


def _fly(course_rate_deg: Callable[[float], float] = lambda t: 0.0,
         beliefs: Beliefs = lambda t, i: 0,
         offset: Offsets = lambda t, i: (0.0, 0.0),
         jitter_deg: float = 0.0) -> BenchResult:
    """A leader flying north at 20 m/s turning at ``course_rate_deg(t)``, its followers in
    their slots (plus ``offset``), with ``beliefs`` as their supervisors' leaders. Errors
    are recorded as the bench records them: against the believed leader."""
    rng = random.Random(4)
    samples: list[Sample] = []
    x = y = course = 0.0
    for k in range(round(SC.duration_s / DT) + 1):
        t = k * DT
        if k:
            course += math.radians(course_rate_deg(t)) * DT
            x += 20.0 * math.sin(course) * DT
            y += 20.0 * math.cos(course) * DT
        c = course + math.radians(rng.uniform(-jitter_deg, jitter_deg))
        pos = {0: (x, y, 0.0)}
        for i, g in SLOTS.items():
            dx, dy = offset(t, i)
            pos[i] = (x + g.along * math.sin(course) + g.cross * math.cos(course) + dx,
                      y + g.along * math.cos(course) - g.cross * math.sin(course) + dy, 0.0)
        dx, dy = offset(t, 0)
        pos[0] = (x + dx, y + dy, 0.0)
        for i, p in pos.items():
            lead = beliefs(t, i)
            s = Sample(t, i, *p, c if i == 0 else course, 20.0, "maintain", "formation",
                       leader_id=lead, role="" if lead is None else
                       ("leader" if lead == i else "follower"))
            if lead is not None and lead == 0 and i != 0:
                g = SLOTS[i]
                s.err_along, s.err_cross, s.err_up = slot_error(p, pos[0], course, g.along,
                                                                g.cross, g.up)
            samples.append(s)
    return BenchResult(SC, "predictive", samples, NAMES, 0, 1.0, {})


def test_a_slow_turn_of_half_a_degree_per_second_is_a_turn() -> None:
    res = _fly(lambda t: 0.5 if 40.0 <= t < 70.0 else 0.0)
    turning = turn_times(res.samples, 0)
    assert turning and min(turning) == pytest.approx(40.0, abs=1.5)
    assert max(turning) == pytest.approx(70.0 + 15.0, abs=1.5)
    m = compute_metrics(res)
    ph = m["aircraft"]["2"]["phases"]
    assert ph["turn"]["samples"] > 0 and math.isfinite(ph["turn"]["rms"])
    assert ph["straight"]["samples"] > 0


def test_turbulence_in_straight_flight_is_no_turn() -> None:
    res = _fly(jitter_deg=0.1)
    assert turn_times(res.samples, 0) == set()


def test_the_course_wobble_of_turbulence_is_no_turn() -> None:
    """In wind and light turbulence the leader's course swings +-3 deg every 8 s (as on the
    bench in 8 m/s): 2.4 deg/s at its fastest, most of a 3 deg/s turn's rate. Only the
    turn, at 60-90 s, is a turn."""
    w = 2.0 * math.pi / 8.0

    def rate(t: float) -> float:
        return 3.0 * w * math.cos(w * t) + \
            (3.0 if 60.0 <= t < 90.0 else 0.0)

    turning = turn_times(_fly(rate).samples, 0)
    assert turning
    assert min(turning) >= 60.0 - 5.0  # at most half the smoothing window early
    assert max(turning) <= 90.0 + 5.0 + 15.0 + 0.5
    assert not any(t < 50.0 for t in turning)


def test_slot_error_splits_into_straight_and_turn() -> None:
    # the follower is 6 m off its slot only during the turn and its recovery
    res = _fly(lambda t: 3.0 if 50.0 <= t < 70.0 else 0.0,
               offset=lambda t, i: (6.0, 0.0) if i == 1 and 50.0 <= t < 85.0 else (0.0, 0.0))
    ph = compute_metrics(res)["aircraft"]["2"]["phases"]
    assert ph["turn"]["rms"] > 5.0 and ph["straight"]["rms"] < 1.0


def test_a_split_counts_as_a_formation_loss_even_in_the_slot() -> None:
    # aircraft 2 ("3") believes it leads from 30 to 50 s while flying exactly in its slot
    res = _fly(beliefs=lambda t, i: 2 if i == 2 and 30.0 <= t < 50.0 else 0)
    m = compute_metrics(res)
    a = m["aircraft"]["3"]
    assert a["formation_losses"] == 1
    assert a["time_out_of_formation_s"] == pytest.approx(20.0, abs=0.2)
    assert a["time_as_leader_s"] == pytest.approx(20.0, abs=0.2)
    assert a["slot_error_max"]["total"] < 1e-6  # measured against its slot, and in it
    assert m["aircraft"]["2"]["formation_losses"] == 0
    sp = m["splits"]
    assert sp["episodes"] == 1 and sp["worst_remerge_s"] == pytest.approx(20.0, abs=0.11)
    assert sp["time_split_s"] == pytest.approx(20.0, abs=0.2) and not sp["unmerged_at_end"]
    assert "formation splits 1" in summary_table(m)


def test_a_split_aircraft_is_measured_against_the_main_leader() -> None:
    # while split, aircraft 2 flies 100 m east of its slot; it records no slot error of its
    # own (it believes it leads), the metrics still see 100 m
    res = _fly(beliefs=lambda t, i: 2 if i == 2 and 30.0 <= t < 50.0 else 0,
               offset=lambda t, i: (100.0, 0.0) if i == 2 and 30.0 <= t < 50.0
               else (0.0, 0.0))
    a = compute_metrics(res)["aircraft"]["3"]
    assert a["slot_error_max"]["total"] == pytest.approx(100.0, abs=1e-6)


def test_a_split_never_merged_is_reported() -> None:
    res = _fly(beliefs=lambda t, i: 1 if i == 1 and t >= 100.0 else 0)
    sp = compute_metrics(res)["splits"]
    assert sp["episodes"] == 1 and sp["unmerged_at_end"] and sp["worst_remerge_s"] is None


def test_a_dead_leader_is_no_split_and_the_successor_leads() -> None:
    # the leader's supervisor dies at 40 s; aircraft 1 takes over, aircraft 2 follows it
    def beliefs(t: float, i: int) -> int | None:
        if t < 40.0:
            return 0
        return None if i == 0 else 1

    res = _fly(beliefs=beliefs)
    by_t = {}
    for s in res.samples:
        by_t.setdefault(s.t, []).append(s)
    assert formation_at(by_t[60.0], 0).main_leader == 1
    m = compute_metrics(res)
    assert m["splits"]["episodes"] == 0
    assert m["aircraft"]["2"]["time_as_leader_s"] == pytest.approx(80.0, abs=0.2)
    assert m["aircraft"]["2"]["follower_s"] == pytest.approx(30.0, abs=0.2)
    # aircraft 2 is measured against its slot behind the successor
    assert m["aircraft"]["3"]["follower_s"] == pytest.approx(110.0, abs=0.2)
    assert m["aircraft"]["3"]["slot_error_max"]["total"] < 100.0
    # the lost leader has no slot in the successor's formation: never a follower
    assert "slot_error_rms" not in m["aircraft"]["1"]
    assert m["aircraft"]["1"]["time_as_leader_s"] == pytest.approx(40.0, abs=0.2)


def test_min_separation_after_the_join_excludes_a_close_pass_during_it() -> None:
    # at 5 s (join at 10 s) aircraft 1 passes 3 m from the leader
    def offset(t: float, i: int) -> tuple[float, float]:
        if i == 1 and abs(t - 5.0) < 1e-9:
            g = SLOTS[1]
            return -g.cross + 3.0, -g.along
        return 0.0, 0.0

    m = compute_metrics(_fly(offset=offset))
    assert m["min_separation_m"] == pytest.approx(3.0, abs=1e-6)
    assert m["min_separation_at_s"] == pytest.approx(5.0)
    assert m["min_separation_after_join_m"] == pytest.approx(40.0, abs=1e-6)
    assert m["min_separation_after_join_at_s"] >= SC.join_s
    assert "after the join 40.0 m" in summary_table(m)


def test_the_main_group_is_the_largest_a_cut_off_leader_is_the_splinter() -> None:
    def at(who: dict[int, int | None]) -> list[Sample]:
        return [Sample(0.0, i, 0.0, 0.0, 0.0, 0.0, 20.0, "maintain", "formation",
                       leader_id=lead) for i, lead in who.items()]

    # the old leader (0) lost its radio and still leads itself; 1 and 2 re-formed on 1
    inst = formation_at(at({0: 0, 1: 1, 2: 1}), original_leader=0)
    assert inst.split and inst.main_leader == 1 and inst.main_group == {1, 2}
    # a blackout: everyone leads itself; groups as large: the original leader's is main
    inst = formation_at(at({0: 0, 1: 1, 2: 2}), original_leader=0)
    assert inst.main_leader == 0 and inst.main_group == {0}
    # one formation
    inst = formation_at(at({0: 0, 1: 0, 2: 0}), original_leader=0)
    assert not inst.split and inst.main_group == {0, 1, 2}
