"""Sines and cosines of the resolution's predicted headings from the distinct headings
(supervisor.avoidance.turns) against one per sample: the same bits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from supervisor.avoidance.turns import turn_sines, turn_sines_reference


@pytest.mark.parametrize("seed", range(40))
def test_distinct_headings_give_the_same_bits_as_every_sample(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nh, ns, k = rng.integers(1, 30), rng.integers(1, 7), 40
    psi0 = float(rng.uniform(-2.0 * math.pi, 2.0 * math.pi))
    shape = (nh, ns) if seed % 2 else (nh, 1)  # in wind, or one row for every speed
    dturn = rng.uniform(-math.pi, math.pi, shape)
    dturn[rng.random(shape) < 0.1] = 0.0  # holding the heading
    w = rng.uniform(0.05, 0.3) * (0.25 * np.arange(k) + 0.125)
    got = turn_sines(psi0, dturn, w)
    want = turn_sines_reference(psi0, dturn, w)
    for g, r in zip(got, want, strict=True):
        assert g.shape == r.shape
        assert np.array_equal(g, r)


def test_a_turn_reaches_its_heading_and_holds_it() -> None:
    w = 0.1 * np.arange(1, 11)
    sin_psi, _ = turn_sines(0.0, np.array([[0.35]]), w)
    assert np.array_equal(sin_psi[0, 0, :3], np.sin(w[:3]))
    assert np.all(sin_psi[0, 0, 3:] == math.sin(0.35))


@pytest.mark.parametrize("seed", range(20))
def test_unique_speeds_is_np_unique(seed: int) -> None:
    from supervisor.avoidance.resolution import unique_speeds

    rng = np.random.default_rng(seed)
    lo, hi = sorted(rng.uniform(12.0, 30.0, 2))
    samples = lo + (hi - lo) * np.linspace(0.0, 1.0, int(rng.integers(1, 6)))
    current = float(rng.choice([lo, hi, rng.uniform(lo, hi), samples[0]]))
    preferred = float(rng.choice([current, hi, rng.uniform(lo, hi)]))
    want = np.unique(np.concatenate((samples, [current, preferred])))
    got = unique_speeds(samples, current, preferred)
    assert got.dtype == want.dtype and np.array_equal(got, want)
