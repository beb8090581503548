"""The resolution's penetration cost computed on the near pairs only
(supervisor.avoidance.penetration) against the straightforward expression: the same bits."""

from __future__ import annotations

import numpy as np
import pytest

from supervisor.avoidance.penetration import penetration_cost, penetration_cost_reference


@pytest.mark.parametrize("seed", range(40))
def test_near_pairs_only_give_the_same_bits_as_every_sample(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nh, ns, peers, k = rng.integers(1, 30), rng.integers(1, 7), rng.integers(1, 5), 40
    # distances from inside emergency space to well clear, some candidates entirely clear
    dist = rng.uniform(0.0, 120.0, (nh, ns, peers, k)) + rng.choice(
        [0.0, 200.0], (nh, ns, peers, 1))
    d2 = dist * dist
    margin = rng.uniform(0.0, 15.0, peers)
    r_e = (10.0 + margin)[:, None]
    r_p = (20.0 + margin)[:, None]
    cost, dmin = penetration_cost(d2, r_e, r_p)
    want_cost, want_dmin = penetration_cost_reference(d2, r_e, r_p)
    assert cost.shape == want_cost.shape and dmin.shape == want_dmin.shape
    assert np.array_equal(cost, want_cost)
    assert np.array_equal(dmin, want_dmin)


def test_all_clear_costs_nothing() -> None:
    d2 = np.full((3, 2, 2, 40), 1e6)
    r = np.array([[10.0], [12.0]])
    cost, dmin = penetration_cost(d2, r, 2.0 * r)
    assert np.array_equal(cost, np.zeros((3, 2)))
    assert np.array_equal(dmin, np.full((3, 2, 2), 1000.0))


def test_emergency_radius_above_personal_still_counts() -> None:
    """Near means inside the larger of the two radii, whichever it is."""
    d2 = np.full((1, 1, 1, 40), 15.0 ** 2)
    r_e, r_p = np.array([[20.0]]), np.array([[10.0]])
    cost, _ = penetration_cost(d2, r_e, r_p)
    want, _ = penetration_cost_reference(d2, r_e, r_p)
    assert cost[0, 0] > 0.0 and np.array_equal(cost, want)
