"""Sines and cosines of the resolution's predicted headings, one per distinct heading.

Each candidate of :meth:`supervisor.avoidance.resolution.CollisionAvoidance._resolve` turns
from the heading ``psi0`` at the same bank-limited rate until it has turned its ``dturn``,
then flies straight: at sample k its heading is ``psi0 + sign(dturn) * min(w[k],
|dturn|)`` with ``w = omega * t``. Until it has turned, every candidate turning the same
way is on the same heading (``psi0 + w[k]`` or ``psi0 - w[k]``); after, each holds its own.
So the sines and cosines of all (candidates x samples), the resolution's dearest step (libm
per element), come from 2 K + one per candidate of them instead of one per sample, put
in place by an index. Every heading is the very float the per-sample expression gives
(:func:`turn_sines_reference`, kept for the tests), so its sine is too.
"""

from __future__ import annotations

import numpy as np

from supervisor.avoidance.cpa import FloatArray


def turn_sines(psi0: float, dturn: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``sin`` and ``cos`` of the headings ``psi0 + sign(dturn) * min(w, |dturn|)``.

    ``dturn`` (...): each candidate's turn (rad, signed); ``w`` (K,): how far a turn has
    got at each sample (rad, non-negative, non-decreasing). Returns two (..., K) arrays.
    """
    sign = np.sign(dturn)
    mag = np.abs(dturn)
    done = psi0 + sign * mag  # the heading once turned (sign * |d| is d: the same float)
    k = w.shape[0]
    # the distinct headings: psi0 + sign * w for sign +1 and -1, then each candidate's own
    heads = np.concatenate((psi0 + w, psi0 + -1.0 * w, done.ravel()))
    # which one each (candidate, sample) is on: min(w, |d|) is w while still turning
    own = (2 * k + np.arange(done.size)).reshape(done.shape)[..., None]
    turning = w < mag[..., None]
    ahead = np.arange(k) + k * (sign <= 0.0)[..., None]  # right turns first, then left
    which = np.where(turning, ahead, own)
    return np.take(np.sin(heads), which), np.take(np.cos(heads), which)


def turn_sines_reference(psi0: float, dturn: FloatArray, w: FloatArray
                         ) -> tuple[FloatArray, FloatArray]:
    """:func:`turn_sines` one sample at a time (what the resolution computed before)."""
    psi = psi0 + np.sign(dturn)[..., None] * np.minimum(w, np.abs(dturn)[..., None])
    return np.sin(psi), np.cos(psi)
