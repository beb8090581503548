"""The resolution's space-penetration cost of every candidate, from squared distances.

:meth:`supervisor.avoidance.resolution.CollisionAvoidance._resolve` scores each candidate
(heading, speed) by how deep its predicted trajectory enters each watched peer's emergency
and personal space over the horizon. Most candidates stay clear of most peers (on the
bench about 60 % of the (candidate, peer) pairs of a busy tick): their penetration is
exactly zero, so the square roots, differences, quotients and means are taken only for the
pairs that come inside the larger radius somewhere. The answers are the very bits the
straightforward expression over every sample gives (:func:`penetration_cost_reference`,
kept for the tests): the square root is monotonic, so the smallest distance is the square
root of the smallest squared distance, and each pair's mean is the same numpy reduction
over the same row of samples.
"""

from __future__ import annotations

import numpy as np

from supervisor.avoidance.cpa import FloatArray

# Cost weights (dimensionless; penetrations are fractions of a radius).
W_EMERGENCY = 100.0  # mean emergency-space penetration over the horizon
W_EMERGENCY_MIN = 200.0  # deepest emergency-space penetration
W_PERSONAL = 10.0  # mean personal-space penetration


def penetration_cost(d2: FloatArray, r_e: FloatArray, r_p: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """The penetration cost of each candidate and its smallest distance to each peer.

    ``d2`` (..., P, K): squared distances to the P watched peers at the K sample times;
    ``r_e``, ``r_p`` (P, 1): each peer's emergency and personal radius (margin included).
    Returns the cost (...) summed over the peers, and the smallest distance (..., P).
    """
    dmin = np.sqrt(d2.min(axis=-1))  # = the smallest of the distances: sqrt is monotonic
    re, rp = r_e[:, 0], r_p[:, 0]
    mean_e = np.zeros(dmin.shape)
    mean_p = np.zeros(dmin.shape)
    near = dmin < np.maximum(re, rp)  # elsewhere both penetrations are 0.0 at every sample
    if near.any():
        dist = np.sqrt(d2[near])  # (M, K)
        peer = np.broadcast_to(np.arange(re.shape[0]), dmin.shape)[near]
        re_n, rp_n = r_e[peer], r_p[peer]  # (M, 1)
        mean_e[near] = (np.maximum(re_n - dist, 0.0) / re_n).mean(axis=-1)
        mean_p[near] = (np.maximum(rp_n - dist, 0.0) / rp_n).mean(axis=-1)
    cost = (
        W_EMERGENCY * mean_e
        + W_PERSONAL * mean_p
        + W_EMERGENCY_MIN * np.maximum(re - dmin, 0.0) / re
    ).sum(axis=-1)
    return cost, dmin


def penetration_cost_reference(d2: FloatArray, r_e: FloatArray, r_p: FloatArray
                               ) -> tuple[FloatArray, FloatArray]:
    """:func:`penetration_cost` the straightforward way, every sample of every pair (what
    the resolution computed before; the tests hold the two to the same bits)."""
    dist = np.sqrt(d2)
    pen_e = np.clip(r_e - dist, 0.0, None) / r_e
    pen_p = np.clip(r_p - dist, 0.0, None) / r_p
    dmin = dist.min(axis=-1)
    cost = (
        W_EMERGENCY * pen_e.mean(axis=-1)
        + W_PERSONAL * pen_p.mean(axis=-1)
        + W_EMERGENCY_MIN * np.clip(r_e[:, 0] - dmin, 0.0, None) / r_e[:, 0]
    ).sum(axis=-1)
    return cost, dmin
