"""Formation flight in wind: speeds over the ground within the airframe's ground-speed range
on that course, and the leader dead-reckoned in the air mass."""

from __future__ import annotations

import itertools
import math

import pytest

from supervisor.formation import PredictiveController, ThesisController
from supervisor.formation.geometry import SlotGeometry
from supervisor.model import AircraftLimits, LocalState
from supervisor.wind import Wind, ground_speed_bounds, predict_in_wind

LIM = AircraftLimits()
SLOT = SlotGeometry(-30.0, 30.0, 0.0, 34.0, 50.0, 4.0, math.hypot(30.0, 30.0))


def behind_slot(leader: LocalState, by: float) -> LocalState:
    """A follower ``by`` metres behind ``SLOT`` of a leader flying north."""
    return LocalState(leader.x + SLOT.cross, leader.y + SLOT.along - by, leader.z,
                      leader.ground_speed, leader.course, 0.0, leader.t)


def test_tailwind_follower_behind_flies_faster_than_the_airspeed_limit_over_the_ground() -> None:
    # leader at 28 m/s over the ground with an 8 m/s tailwind (20 m/s airspeed)
    lead = LocalState(0.0, 0.0, 100.0, 28.0, 0.0, 0.0, 0.0)
    ctrl = PredictiveController(LIM)
    tail = Wind(0.0, 8.0)
    out = ctrl.update(behind_slot(lead, 20.0), lead, SLOT, 0.0, wind=tail)
    assert out.proposal.speed is not None
    assert LIM.max_speed < out.proposal.speed <= ground_speed_bounds(0.0, tail, LIM)[1] + 1e-9
    # without a wind estimate: the airspeed range, as before (and said to be limited)
    still = PredictiveController(LIM).update(behind_slot(lead, 20.0), lead, SLOT, 0.0)
    assert still.proposal.speed == pytest.approx(LIM.max_speed)
    assert still.speed_limited and "speed limited" in still.proposal.reason


def test_headwind_follower_ahead_slows_below_the_airspeed_minimum_over_the_ground() -> None:
    lead = LocalState(0.0, 0.0, 100.0, 12.0, 0.0, 0.0, 0.0)
    head = Wind(0.0, -8.0)
    out = PredictiveController(LIM).update(behind_slot(lead, -15.0), lead, SLOT, 0.0, wind=head)
    assert out.proposal.speed is not None
    lo = ground_speed_bounds(out.proposal.heading or 0.0, head, LIM)[0]
    assert lo - 1e-9 <= out.proposal.speed < LIM.min_speed
    # the thesis baseline matches the leader's 12 m/s over the ground (it was clamped to 15)
    thesis = ThesisController(LIM)
    thesis.update(behind_slot(lead, 0.0), lead.predict(-0.2), SLOT, -0.2, wind=head)
    t_out = thesis.update(behind_slot(lead, 0.0), lead, SLOT, 0.0, wind=head)
    assert t_out.proposal.speed == pytest.approx(12.0)


def test_a_speed_beyond_the_wind_bounds_is_clamped_and_flagged() -> None:
    lead = LocalState(0.0, 0.0, 100.0, 33.0, 0.0, 0.0, 0.0)
    tail = Wind(0.0, 8.0)
    out = PredictiveController(LIM).update(behind_slot(lead, 40.0), lead, SLOT, 0.0, wind=tail)
    hi = ground_speed_bounds(out.proposal.heading or 0.0, tail, LIM)[1]
    assert out.proposal.speed == pytest.approx(hi)
    assert out.speed_limited


def test_predict_in_wind_is_the_constant_turn_model_in_still_air() -> None:
    s = LocalState(10.0, -5.0, 100.0, 20.0, 0.3, 1.0, 0.0, turn_rate=0.05)
    for dt in (0.0, 1.0, 7.0):
        a, b = predict_in_wind(s, 0.05, Wind(0.0, 0.0), dt), s.predict(dt)
        assert (a.x, a.y, a.z, a.course) == pytest.approx((b.x, b.y, b.z, b.course), abs=1e-9)
        assert a.ground_speed == pytest.approx(20.0)


def test_predict_in_wind_turns_the_air_heading_and_drifts() -> None:
    wind = Wind(0.0, -8.0)  # from the north
    # 20 m/s airspeed heading north into it: 12 m/s over the ground
    s = LocalState(0.0, 0.0, 100.0, 12.0, 0.0, 0.0, 0.0)
    rate = math.radians(4.0)
    half = predict_in_wind(s, rate, wind, math.pi / rate)  # a 180 deg reversal
    assert half.course == pytest.approx(math.pi, abs=1e-9)
    assert half.ground_speed == pytest.approx(28.0)  # downwind now
    # the turn's diameter in the air mass, plus the drift of the wind meanwhile
    radius = 20.0 / rate
    assert half.x == pytest.approx(2 * radius)
    assert half.y == pytest.approx(-8.0 * math.pi / rate)
    # course rate is the derivative of the ground course (numerically)
    a, b = predict_in_wind(s, rate, wind, 10.0), predict_in_wind(s, rate, wind, 10.001)
    assert a.turn_rate == pytest.approx((b.course - a.course) / 0.001, rel=1e-3)


def test_predictive_dead_reckons_a_turning_leader_in_wind_better_than_over_the_ground() -> None:
    """A leader reversing in an 8 m/s wind at 4.3 deg/s, its reports 3 s old: the air-mass
    model places it within centimetres; the constant ground-turn model is 2.7 m off (the
    ground course turns unevenly and the ground speed swings through the reversal)."""
    wind = Wind(0.0, -8.0)
    rate = math.radians(4.3)
    truth0 = LocalState(0.0, 0.0, 100.0, 12.0, 0.0, 0.0, 0.0)
    reports = [predict_in_wind(truth0, rate, wind, 10.0 + 0.2 * k) for k in range(10)]
    reports = [LocalState(r.x, r.y, r.z, r.ground_speed, r.course, 0.0, r.t) for r in reports]
    now = reports[-1].t + 3.0
    truth = predict_in_wind(truth0, rate, wind, now)
    own = behind_slot(reports[-1], 0.0)
    errs = {}
    for name, w in (("air", wind), ("ground", None)):
        ctrl = PredictiveController(LIM)
        for r in reports:
            ctrl.update(own, r, SLOT, r.t, wind=w)
        est = ctrl.leader_estimate(now)
        assert est is not None
        errs[name] = math.hypot(est.x - truth.x, est.y - truth.y)
    assert errs["air"] < 0.1
    assert errs["ground"] > 2.0


def test_formation_turn_rate_in_wind_keeps_the_slots_margins_at_every_heading() -> None:
    from supervisor.formation.templates import make_formation
    from supervisor.formation.turns import (
        course_rate_limit,
        formation_turn_rate,
        leader_turn_limit,
    )

    v3 = make_formation("v", 3, 40.0)
    calm = leader_turn_limit(v3, LIM, 20.0)
    assert calm is not None
    rates = [leader_turn_limit(v3, LIM, 20.0, w) for w in (0.0, 2.0, 4.0, 8.0)]
    assert rates[0] == calm
    assert all(a is not None and b is not None and a > b for a, b in itertools.pairwise(rates))
    w8 = rates[-1]
    assert w8 is not None
    # at the limit, heading into an 8 m/s wind: the course turns V_a / V_g faster than the
    # heading, and the inside slot's airspeed still keeps the 3 m/s reserve
    course_rate = course_rate_limit(w8, 0.0, 20.0, Wind(0.0, -8.0))
    assert course_rate == pytest.approx(w8 * 20.0 / 12.0)
    inside_cross = max(abs(v3.slot_geometry(d.name).cross) for d in v3.followers())
    assert 20.0 - course_rate * inside_cross >= LIM.min_speed + 3.0 - 0.1
    # downwind the course turns slower than the heading; no wind: the same
    assert course_rate_limit(w8, math.pi, 20.0, Wind(0.0, -8.0)) == pytest.approx(w8 * 20 / 28)
    assert course_rate_limit(w8, 1.0, 20.0, None) == w8
    # a wind as strong as the airspeed leaves no turn at all; bad winds are refused
    assert formation_turn_rate([v3.slot_geometry("2")], LIM, 20.0, wind_speed=20.0) == 0.0
    with pytest.raises(ValueError):
        formation_turn_rate([], LIM, 20.0, wind_speed=-1.0)


def test_predictive_moves_the_dead_reckoned_leader_with_the_gust_it_meets() -> None:
    """A gust after the leader's last report is in no report yet; the follower, in the same
    air, carries the leader with the gust it meets itself (velocity and drift since the
    report); without a gust history, or with ``gust_dead_reckoning`` off, it does not."""
    from supervisor.formation.predictive import PredictiveParams

    lead = LocalState(0.0, 0.0, 100.0, 20.0, 0.0, 0.0, 0.0)  # reported at t = 0
    own = behind_slot(lead.predict(1.5), 0.0)

    def estimate(gusty: bool, **params: object) -> LocalState:
        ctrl = PredictiveController(LIM, PredictiveParams(**params))  # type: ignore[arg-type]
        for k in range(16):  # the follower's ticks, 0 .. 1.5 s; the gust starts at 0.5 s
            t = 0.1 * k
            g = 2.0 if gusty and t >= 0.5 else 0.0
            ctrl.update(own, lead, SLOT, t, wind=Wind(0.0, 0.0, gust_east=g))
        est = ctrl.leader_estimate(1.5)
        assert est is not None
        return est

    calm = estimate(False)
    assert (calm.x, calm.y) == pytest.approx((0.0, 30.0))
    gust = estimate(True)
    ve = gust.ground_speed * math.sin(gust.course)
    assert ve == pytest.approx(2.0, abs=1e-6)  # the leader drifts with the air
    assert gust.x == pytest.approx(2.0, abs=0.15)  # 2 m/s for the 1 s since the gust
    assert gust.y == pytest.approx(30.0, abs=1e-6)
    off = estimate(True, gust_dead_reckoning=False)
    assert (off.x, off.y) == pytest.approx((0.0, 30.0))
