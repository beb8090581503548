"""Leader intent (issue 15): the frame, the announced path, the tracker's distrust, the hooks.

Fast, no flight model: the bench's closed loop with intent on, off and lying is in
``test_intent_bench.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hil.announce import plan_intent
from hil.nodes import OwnPlan, PlanLeg
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.intent import (
    AnnouncedPath,
    AnnouncedTurn,
    Intent,
    IntentParams,
    IntentTracker,
    fly_announced,
    intent_from_values,
    intent_values,
    within,
)
from supervisor.formation.predictive import PredictiveController
from supervisor.io.contract import Contract
from supervisor.model import AircraftLimits, LocalState

DBC = Path(__file__).resolve().parents[1] / "can_dbc" / "uav_formation.dbc"
RIGHT_90 = AnnouncedTurn(t_start=2.0, rate=math.radians(5.0), heading=math.radians(90.0))


def north(t: float = 0.0, x: float = 0.0, y: float = 0.0) -> LocalState:
    return LocalState(x, y, 300.0, 20.0, 0.0, 0.0, t)


def test_intent_crosses_the_bus_protected_and_keeps_its_meaning() -> None:
    tx, rx = Contract.load(DBC), Contract.load(DBC)
    intent = Intent(10.0, 0.0, 21.0, AnnouncedTurn(13.0, -math.radians(4.28),
                                                   math.radians(315.0)))
    values = intent_values(intent, tov_ms=123_456_789)
    fid, data = tx.encode("SUP_OwnIntent", values)
    assert fid == 0x1F2
    _, got = rx.decode(fid, data)
    back = intent_from_values(got, t_valid=10.0)
    assert back.turn is not None
    assert back.turn.t_start == pytest.approx(13.0)
    assert back.turn.rate == pytest.approx(-math.radians(4.25))  # 0.25 deg/s steps
    assert math.degrees(back.turn.heading) == pytest.approx(315.0, abs=0.36)
    assert back.cmd_speed == pytest.approx(21.0)
    assert int(got["TimeOfValidity"]) == 123_456_789 % 65536
    # the radio's frame is protected too: a flipped bit is rejected
    fid, data = tx.encode("RADIO_PeerIntent03", values)
    bad = bytearray(data)
    bad[5] ^= 0x10
    with pytest.raises(Exception, match="CRC"):
        rx.decode(fid, bytes(bad))


def test_a_turn_the_frame_cannot_carry_is_not_announced() -> None:
    far = Intent(0.0, 0.0, 20.0, AnnouncedTurn(30.0, math.radians(5.0), 1.0))
    fast = Intent(0.0, 0.0, 20.0, AnnouncedTurn(1.0, math.radians(25.0), 1.0))
    for i in (far, fast):
        assert intent_from_values(intent_values(i, 0), 0.0).turn is None


def test_the_announced_path_lags_the_command_and_ends_on_the_heading() -> None:
    """Command turning 5 deg/s from 2 s to 20 s; the heading a first-order 1 s behind."""
    s, intent = north(), Intent(0.0, 0.0, 20.0, RIGHT_90)
    assert fly_announced(s, intent, 1.9, None, lag_s=1.0).course == pytest.approx(0.0)
    roll_in = fly_announced(s, intent, 3.0, None, lag_s=1.0)
    assert math.degrees(roll_in.turn_rate) == pytest.approx(5.0 * (1 - math.exp(-1)), abs=0.05)
    mid = fly_announced(s, intent, 12.0, None, lag_s=1.0)  # command at 50 deg, 5 deg behind
    assert math.degrees(mid.course) == pytest.approx(45.0, abs=0.05)
    assert mid.turn_rate == pytest.approx(math.radians(5.0), rel=1e-3)
    end = fly_announced(s, intent, 40.0, None, lag_s=1.0)
    assert math.degrees(end.course) == pytest.approx(90.0, abs=0.02)  # lag cut at 6 tau
    assert end.turn_rate == 0.0
    # 18 s of turn on a radius of 20/(5 deg/s) = 229 m, then east: x grows, y stays
    later = fly_announced(s, intent, 41.0, None, lag_s=1.0)
    assert later.x - end.x == pytest.approx(20.0, abs=0.01)
    assert later.y == pytest.approx(end.y, abs=0.01)
    # about the arc of the command 1 s late: 3 s north, then the radius 20/(5 deg/s)
    assert end.y == pytest.approx(3 * 20.0 + 20.0 / math.radians(5.0), abs=2.0)


def _feed(tr: IntentTracker, course_of, intent_of, t_end: float, dt: float = 0.2) -> None:
    """Reports of a leader whose course is ``course_of(t)``, each with ``intent_of(t)``
    (None: not announced)."""
    s = north()
    t = 0.0
    while t <= t_end + 1e-9:
        c = course_of(t)
        s = LocalState(s.x + 20.0 * math.sin(c) * dt, s.y + 20.0 * math.cos(c) * dt, 300.0,
                       20.0, c, 0.0, t, (c - course_of(t - dt)) / dt)
        intent = intent_of(t)
        if intent is not None:
            tr.intent(1, intent)
        tr.observe(1, s, now=t + 0.1)
        tr.path(1, s, t + 0.1)  # as the supervisor asks, every tick
        t = round(t + dt, 6)


def _honest_course(t: float) -> float:
    return math.radians(min(max(t - 3.0, 0.0) * 5.0, 90.0))


def _intent(t: float) -> Intent:
    turning = RIGHT_90.t_start <= t <= RIGHT_90.t_start + 18.0
    return Intent(t, RIGHT_90.rate if turning else 0.0, 20.0, RIGHT_90)


def test_an_honest_leader_is_believed_once_checked() -> None:
    tr = IntentTracker()
    _feed(tr, lambda t: 0.0, _intent, 1.0)
    s = north(1.0)
    assert tr.path(1, s, 1.1) is None  # nothing checked yet
    tr = IntentTracker()
    _feed(tr, _honest_course, _intent, 15.0)
    last = tr._peers[1].pairs[-1][0]
    assert tr.path(1, last, 15.1) is not None  # in the turn
    _feed(tr, _honest_course, _intent, 40.0)
    assert tr.counters["intent_contradicted"] == 0
    assert tr.counters["intent_pairs"] > 100
    assert not tr.distrusted(1, 40.1)
    last = tr._peers[1].pairs[-1][0]
    assert tr.path(1, last, 40.1) is None  # flown and settled: the states are as good


def test_a_leader_that_announced_a_turn_and_flew_straight_is_distrusted() -> None:
    tr = IntentTracker()
    _feed(tr, lambda t: 0.0, _intent, 12.0)
    assert tr.counters["intent_contradicted"] == 1
    assert tr.distrusted(1, 12.1)
    # turning the other way: caught about a second after the turn shows (its heading has
    # then gone the wrong way by more than 1 deg/s over the check window)
    tr = IntentTracker()
    _feed(tr, lambda t: -_honest_course(t), _intent, 3.6)
    assert tr.counters["intent_contradicted"] == 0
    _feed(tr, lambda t: -_honest_course(t), _intent, 4.4)
    assert tr.counters["intent_contradicted"] == 1
    assert tr.distrusted(1, 12.1)
    last = LocalState(0.0, 240.0, 300.0, 20.0, 0.0, 0.0, 12.0)
    assert tr.path(1, last, 12.1) is None
    assert not tr.distrusted(1, 12.1 + tr.params.distrust_s + 100.0)


def test_a_leader_that_stops_announcing_is_not_held_to_what_it_announced() -> None:
    """A leader steered off its plan (its collision avoidance) stops announcing: the states
    it sends without intent are not checked against the turn it announced before, and once
    it has announced nothing for ``withdrawn_s`` that turn is dropped, so its announcements
    when it resumes are checked afresh. One lost intent is not a withdrawal."""
    def away(t: float) -> float:  # the announced right turn, then 4 s of escape to the left
        return _honest_course(t) if t < 8.0 or t >= 12.0 else math.radians(-40.0)

    def silent(t: float) -> Intent | None:
        return None if 8.0 <= t < 12.0 else _intent(t)

    tr = IntentTracker()
    _feed(tr, away, silent, 20.0)
    assert tr.counters["intent_contradicted"] == 0
    assert tr.counters["intent_withdrawn"] == 1
    assert tr.counters["intent_unmatched"] == 20
    # the same escape announced through (the intent kept coming): a contradiction
    tr = IntentTracker()
    _feed(tr, away, _intent, 20.0)
    assert tr.counters["intent_contradicted"] == 1
    # withdrawn, then announcing the rest of the turn again but flying straight on: checked
    # afresh from its new reports, failed, and not believed (not distrusted either: an
    # aircraft just back on its plan may still be settling onto it)
    tr = IntentTracker()
    _feed(tr, lambda t: _honest_course(t) if t < 8.0 else math.radians(-40.0), silent, 17.0)
    assert tr.counters["intent_withdrawn"] == 1
    assert tr.counters["intent_unsettled"] >= 1
    assert tr.counters["intent_contradicted"] == 0
    assert not tr._peers[1].verified
    last = tr._peers[1].pairs[-1][0]
    assert tr.path(1, last, 17.1) is None
    # settling back within a second and a half of announcing again: believed once checked
    def back(t: float) -> float:
        return _honest_course(t) if t < 8.0 or t >= 13.0 else math.radians(-40.0)

    tr = IntentTracker()
    _feed(tr, back, silent, 20.0)
    assert tr.counters["intent_contradicted"] == 0
    assert tr._peers[1].verified
    # one report in a few without its intent (lost): nothing dropped, the check goes on
    tr = IntentTracker()
    _feed(tr, lambda t: 0.0, lambda t: None if round(t / 0.2) % 4 == 3 else _intent(t), 12.0)
    assert tr.counters["intent_withdrawn"] == 0
    assert tr.counters["intent_contradicted"] == 1


def test_the_checks_widen_with_the_sender_s_course_scatter() -> None:
    """Turbulence swings an honest leader's course by a few degrees either way: the angle
    checks widen by twice the RMS scatter of its course about the paths it flew as
    announced (learnt from its first reports), so its gusts are not taken for lies, while a
    liar is still caught."""
    def gusty(t: float) -> float:  # the honest turn, swung +-5 deg with a 6 s period
        return _honest_course(t) + math.radians(5.0) * math.sin(2.0 * math.pi * t / 6.0)

    fixed = IntentTracker(IntentParams(noise_gate=0.0))  # the checks not widened
    _feed(fixed, gusty, _intent, 40.0)
    assert fixed.counters["intent_contradicted"] == 1  # taken for a liar
    tr = IntentTracker()
    _feed(tr, gusty, _intent, 40.0)
    assert tr.counters["intent_contradicted"] == 0
    assert 2.0 < math.degrees(math.sqrt(tr._peers[1].noise2)) < 6.0  # about its swing
    # the same gusts, a turn announced right and flown left: caught
    liar = IntentTracker()
    _feed(liar, lambda t: -gusty(t), _intent, 8.0)
    assert liar.counters["intent_contradicted"] == 1


def test_predictive_feeds_an_announced_turn_forward_before_it_shows() -> None:
    """A leader straight north, about to turn right in 0.5 s: with its intent the follower's
    heading already leans right; without, it holds north; and an intent anchored on
    another report is not used."""
    lim = AircraftLimits()
    slot = SlotGeometry(-40.0, 40.0, 0.0, 20.0, 80.0)
    leader = north(10.0)
    own = LocalState(40.0, -40.0, 300.0, 20.0, 0.0, 0.0, 10.0)
    path = AnnouncedPath(leader, Intent(10.0, 0.0, 20.0, AnnouncedTurn(
        10.0, math.radians(5.0), math.radians(90.0))), lag_s=0.5)
    plain, told, stale = (PredictiveController(lim) for _ in range(3))
    h_plain = plain.update(own, leader, slot, 10.0).proposal.heading
    told.set_intent(path)
    h_told = told.update(own, leader, slot, 10.0).proposal.heading
    stale.set_intent(AnnouncedPath(north(9.8), path.intent, 0.5))
    h_stale = stale.update(own, leader, slot, 10.0).proposal.heading
    assert h_plain is not None and h_told is not None and h_stale is not None
    # the mean course rate over the next intent_lead_s (0.5 s), times heading_lead_s (1 s):
    # the lagged roll-in turns 5 x 0.5 - 5 x 0.5 x (1 - 1/e) = 0.92 deg in that time
    assert math.degrees(h_told - h_plain) == pytest.approx(1.84, abs=0.1)
    assert h_stale == pytest.approx(h_plain)


def test_the_bench_plan_announces_its_next_turn_and_the_liar_mirrors_it() -> None:
    plan = OwnPlan([PlanLeg(0.0, 0.0, 0.0, 20.0), PlanLeg(30.0, math.radians(90.0), 0.0, 20.0)],
                   300.0, turn_rate=math.radians(5.0))
    assert plan_intent(plan, 10.0).turn is None  # 20 s ahead: beyond what the frame says
    ahead = plan_intent(plan, 20.0)
    assert ahead is not None and ahead.turn is not None and ahead.cmd_rate == 0.0
    assert ahead.turn.t_start == 30.0 and ahead.turn.rate > 0.0
    assert math.degrees(ahead.turn.heading) == pytest.approx(90.0)
    during = plan_intent(plan, 35.0)
    assert during is not None and during.cmd_rate == pytest.approx(math.radians(5.0))
    lie = plan_intent(plan, 20.0, lie=True)
    assert lie is not None and lie.turn is not None and lie.turn.rate < 0.0
    assert math.degrees(lie.turn.heading) == pytest.approx(270.0)
    after = plan_intent(plan, 60.0)  # the turn just flown, its target held
    assert after is not None and after.turn is not None and after.cmd_rate == 0.0
    assert after.turn.t_start == 30.0


def test_an_announced_path_is_never_far_from_the_reports() -> None:
    """A liar's path (mirrored turn) is held within the bound of the reports' estimate."""
    reported = LocalState(0.0, 100.0, 300.0, 20.0, math.radians(20.0), 0.0, 5.0, 0.07)
    lied = LocalState(-30.0, 95.0, 300.0, 20.0, math.radians(-20.0), 0.0, 5.0, -0.07)
    held = within(lied, reported, 10.0)
    assert math.hypot(held.x - reported.x, held.y - reported.y) == pytest.approx(10.0)
    assert abs(math.degrees(held.course - reported.course)) < 40.0 * 10.0 / 30.4 + 0.1
    assert within(reported, reported, 10.0) == reported
