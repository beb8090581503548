"""Wind triangle: estimate from own telemetry, and course/ground speed -> heading/airspeed."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from supervisor.model import AircraftLimits
from supervisor.wind import Wind, WindEstimator, air_targets

LIM = AircraftLimits()


def _ground(heading: float, airspeed: float, wind: Wind) -> tuple[float, float]:
    ve = airspeed * math.sin(heading) + wind.east
    vn = airspeed * math.cos(heading) + wind.north
    return math.hypot(ve, vn), math.atan2(ve, vn) % (2 * math.pi)


def test_estimator_recovers_a_steady_wind_while_manoeuvring() -> None:
    true = Wind(4.0, -3.0)
    est = WindEstimator(tau_s=5.0, settle_s=3.0)
    assert est.wind(0.0) is None
    for k in range(400):
        t = 0.1 * k
        heading = math.radians(45.0 + 30.0 * math.sin(0.2 * t))
        gs, course = _ground(heading, 20.0, true)
        est.update(t, gs, course, 20.0, heading)
        if t < 2.9:
            assert est.wind(t) is None  # not settled yet
    w = est.wind(40.0)
    assert w is not None
    assert (w.east, w.north) == pytest.approx((4.0, -3.0), abs=1e-6)
    assert est.wind(40.0 + 10.0) is None  # silence: no estimate to steer by


def test_estimator_rejects_bad_samples_and_restarts_after_a_gap() -> None:
    est = WindEstimator(settle_s=0.0)
    est.update(0.0, 20.0, 0.0, math.nan, 0.0)
    est.update(0.0, 20.0, 0.0, 2.0, 0.0)  # airspeed below any flight: on the ground
    est.update(0.0, 60.0, 0.0, 20.0, math.pi)  # 60 m/s of "wind": a wrong heading
    assert est.rejected == 3 and est.wind(0.0) is None
    est.update(1.0, 22.0, 0.0, 20.0, 0.0)
    est.update(20.0, 18.0, 0.0, 20.0, 0.0)  # after a gap: the new sample alone
    w = est.wind(20.0)
    assert w is not None and w.north == pytest.approx(-2.0)


@settings(max_examples=300, deadline=None)
@given(course=st.floats(0, 2 * math.pi), gs=st.floats(LIM.min_speed, LIM.max_speed - 6),
       we=st.floats(-6, 6), wn=st.floats(-6, 6))
def test_air_targets_fly_the_course_and_ground_speed(course: float, gs: float, we: float,
                                                     wn: float) -> None:
    wind = Wind(we, wn)
    heading, airspeed = air_targets(course, gs, wind, LIM)
    assert airspeed is not None
    got_gs, got_course = _ground(heading, airspeed, wind)
    assert math.remainder(got_course - course, 2 * math.pi) == pytest.approx(0.0, abs=1e-6)
    if LIM.min_speed < airspeed < LIM.max_speed:  # not clamped: the ground speed too
        assert got_gs == pytest.approx(gs, rel=1e-6)


def test_clamped_airspeed_keeps_the_track_and_still_air_passes_through() -> None:
    # 10 m/s tailwind, 18 m/s over the ground wanted: 8 m/s of airspeed would stall
    heading, airspeed = air_targets(0.0, 18.0, Wind(0.0, 10.0), LIM)
    assert airspeed == LIM.min_speed and heading == pytest.approx(0.0)
    # crosswind from the west, flying north: crab into it (left of track is west... the
    # air moves east, so the nose points west of north)
    heading, _ = air_targets(0.0, 20.0, Wind(5.0, 0.0), LIM)
    assert math.remainder(heading, 2 * math.pi) < 0.0
    assert air_targets(1.0, 20.0, None, LIM) == (1.0, 20.0)
    h, v = air_targets(0.0, None, Wind(5.0, 0.0), LIM, airspeed_now=20.0)
    assert v is None and math.remainder(h, 2 * math.pi) == pytest.approx(-math.asin(0.25))


def test_ground_speed_bounds_are_the_airspeed_range_over_the_ground() -> None:
    import math

    from supervisor.model import AircraftLimits
    from supervisor.wind import Wind, air_targets, ground_speed_bounds

    lim = AircraftLimits()
    assert ground_speed_bounds(0.0, None, lim) == (lim.min_speed, lim.max_speed)
    assert ground_speed_bounds(0.0, Wind(0.0, -8.0), lim) == (7.0, 20.0)  # headwind
    assert ground_speed_bounds(0.0, Wind(0.0, 8.0), lim) == (23.0, 36.0)  # tailwind
    lo, hi = ground_speed_bounds(0.0, Wind(0.0, 8.0), lim, reserve=3.0)
    assert (lo, hi) == (26.0, 33.0)
    # the wind triangle flies exactly the airspeed limits at the bounds, from any side
    for k in range(12):
        course = k * math.pi / 6
        w = Wind(5.0, -6.0)
        lo, hi = ground_speed_bounds(course, w, lim)
        assert math.isclose(air_targets(course, lo, w, lim)[1], lim.min_speed, abs_tol=1e-9)
        assert math.isclose(air_targets(course, hi, w, lim)[1], lim.max_speed, abs_tol=1e-9)
    # a wind stronger than the airframe: never a negative ground speed
    assert ground_speed_bounds(0.0, Wind(0.0, -30.0), lim) == (0.0, 0.0)


def test_estimator_separates_a_gust_from_the_mean_wind() -> None:
    est = WindEstimator(tau_s=10.0, settle_s=1.0, gust_tau_s=1.0)
    heading = 0.0
    for k in range(301):  # 30 s in a steady 5 m/s easterly flow
        gs, course = _ground(heading, 20.0, Wind(5.0, 0.0))
        est.update(0.1 * k, gs, course, 20.0, heading)
    w = est.wind(30.0)
    assert w is not None and w.gust_east == pytest.approx(0.0, abs=0.05)
    assert w.recent().east == pytest.approx(5.0, abs=0.05)
    for k in range(301, 331):  # a 3 m/s gust toward the north, for 3 s
        gs, course = _ground(heading, 20.0, Wind(5.0, 3.0))
        est.update(0.1 * k, gs, course, 20.0, heading)
    w = est.wind(33.0)
    assert w is not None
    assert w.north < 1.0  # the mean barely moved
    assert w.recent().north == pytest.approx(3.0, abs=0.3)  # the recent wind has the gust
    assert w.gust_north == pytest.approx(w.recent().north - w.north)
