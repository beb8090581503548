"""The own position filter: GPS white noise smoothed with the reported velocity, turns
followed without lag, jumps and gaps taken as they are."""

from __future__ import annotations

import math
import random

import pytest

from supervisor.posfilter import PositionFilter, PositionFilterParams

RATE_HZ = 10.0
SPEED = 20.0


def _circle(t: float, radius: float = 150.0) -> tuple[float, float, float]:
    """Position and course of an aircraft on a circle (clockwise) at SPEED."""
    w = SPEED / radius
    a = w * t
    return radius * math.sin(a), radius * math.cos(a), (a + 0.5 * math.pi) % (2 * math.pi)


def _fly(f: PositionFilter, seconds: float, sigma: float, rng: random.Random,
         turning: bool) -> tuple[float, float]:
    """RMS error of the raw fixes and of the filtered positions after a 5 s settling."""
    raw = filt = 0.0
    n = 0
    for k in range(int(seconds * RATE_HZ)):
        t = k / RATE_HZ
        if turning:
            x, y, course = _circle(t)
        else:
            x, y, course = SPEED * t * math.sin(1.0), SPEED * t * math.cos(1.0), 1.0
        mx, my = x + rng.gauss(0.0, sigma), y + rng.gauss(0.0, sigma)
        fx, fy = f.update(t, mx, my, SPEED, course)
        if t >= 5.0:
            raw += (mx - x) ** 2 + (my - y) ** 2
            filt += (fx - x) ** 2 + (fy - y) ** 2
            n += 1
    return math.sqrt(raw / n), math.sqrt(filt / n)


@pytest.mark.parametrize("turning", [False, True])
def test_white_noise_shrinks_to_a_quarter(turning: bool) -> None:
    raw, filt = _fly(PositionFilter(), 120.0, 2.7, random.Random(7), turning)
    assert raw == pytest.approx(2.7 * math.sqrt(2.0), rel=0.1)
    assert filt < 0.3 * raw  # sqrt(alpha / (2 - alpha)) = 0.23 at 10 Hz and 1 s


def test_exact_fixes_in_a_tight_turn_are_kept_to_a_centimetre() -> None:
    """The mean of the two velocities follows the arc: no lag behind a turn."""
    _, filt = _fly(PositionFilter(), 60.0, 0.0, random.Random(1), turning=True)
    assert filt < 0.01


def test_no_smoothing_passes_the_fixes_through() -> None:
    f = PositionFilter(PositionFilterParams(tau_s=0.0))
    assert f.update(0.0, 1.0, 2.0, SPEED, 0.0) == (1.0, 2.0)
    assert f.update(0.1, 5.0, 9.0, SPEED, 0.0) == (5.0, 9.0)
    assert f.restarts == 0


def test_a_jump_past_the_gate_and_a_gap_restart_on_the_fix() -> None:
    f = PositionFilter()
    f.update(0.0, 0.0, 0.0, SPEED, 0.0)
    x, y = f.update(0.1, 0.5, 2.0, SPEED, 0.0)  # 0.5 m east of the dead-reckoned 2 m north
    assert (x, y) != (0.5, 2.0) and 0.0 < x < 0.5
    assert f.update(0.2, 40.0, 4.0, SPEED, 0.0) == (40.0, 4.0)  # 40 m off: a real jump
    assert f.restarts == 1
    assert f.update(5.0, 41.0, 100.0, SPEED, 0.0) == (41.0, 100.0)  # after a 4.8 s gap
    assert f.update(4.0, 0.0, 0.0, SPEED, 0.0) == (0.0, 0.0)  # time went backwards
    assert f.restarts == 3


def test_a_bias_step_is_followed_within_a_few_time_constants() -> None:
    f = PositionFilter()
    for k in range(50):
        f.update(k / RATE_HZ, 0.0, SPEED * k / RATE_HZ, SPEED, 0.0)
    for k in range(50, 100):  # the fixes move 10 m east (under the gate): a new bias
        x, _ = f.update(k / RATE_HZ, 10.0, SPEED * k / RATE_HZ, SPEED, 0.0)
    assert x == pytest.approx(10.0 * (1.0 - math.exp(-4.9)), abs=0.01)


@pytest.mark.parametrize("kw", [{"tau_s": -1.0}, {"tau_s": math.nan}, {"gate_m": 0.0},
                                {"max_gap_s": -2.0}])
def test_bad_params_are_refused(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="position filter"):
        PositionFilterParams(**kw)
