"""supervisor.periodic: a frame's rate is its own, whatever the loop's rate and jitter."""

from __future__ import annotations

import random

import pytest

from supervisor.periodic import Periodic


def sends(p: Periodic, ticks: list[float]) -> list[float]:
    return [t for t in ticks if p.due(t)]


@pytest.mark.parametrize(("loop_hz", "frame_hz"), [(10, 10), (10, 2), (10, 1), (20, 10),
                                                   (50, 10), (25, 10), (10, 3)])
def test_the_rate_is_the_frames_own(loop_hz: int, frame_hz: int) -> None:
    ticks = [k / loop_hz for k in range(60 * loop_hz)]  # a minute; k * 0.1 is not exact
    out = sends(Periodic(1.0 / frame_hz), ticks)
    rate = (len(out) - 1) / (out[-1] - out[0])
    assert rate == pytest.approx(min(frame_hz, loop_hz), rel=0.05 if frame_hz != 3 else 0.1)


def test_jitter_around_the_target_does_not_halve_the_rate() -> None:
    rng = random.Random(1)
    ticks = [k * 0.1 + rng.uniform(-0.01, 0.01) for k in range(600)]
    out = sends(Periodic(0.1), ticks)
    assert len(out) >= 595


def test_a_stalled_loop_does_not_burst() -> None:
    p = Periodic(0.1)
    assert p.due(0.0) and not p.due(0.05) and p.due(0.1)
    assert p.due(5.0)  # two seconds' worth missed: one frame, not twenty
    assert not p.due(5.05) and p.due(5.1)
    p.reset()
    assert p.due(5.11)


def test_a_bad_period_is_refused() -> None:
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="period"):
            Periodic(bad)
