"""Closest point of approach (CPA) between aircraft flying straight at constant velocity.

The collision avoidance module's first question about every peer is "when will it be closest,
and how close?". With both aircraft on straight lines, the relative position is
``r(t) = r0 + v t`` and its norm is smallest at ``tcpa = -(r0 . v) / |v|^2``. A CPA in the
past (diverging aircraft) is clamped to ``tcpa = 0``: the closest they will ever be again is
now. With (near) zero relative velocity the distance never changes, so ``tcpa = 0`` too.

Two implementations that must agree: :func:`cpa` (plain Python, cheapest for a handful of
peers) and :func:`cpa_many` / :func:`cpa_arrays` (numpy, cheaper for many peers; the break-even
point is measured by ``benchmarks/bench_modules.py``). Both are 3D, ENU metres and m/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from supervisor.model import LocalState

#: Relative speeds below this (m/s) count as "not moving relative to each other".
REL_SPEED_EPS = 1e-6

FloatArray = npt.NDArray[np.float64]


def cpa(own: LocalState, other: LocalState) -> tuple[float, float]:
    """Time to (s, >= 0) and distance at (m) the closest point of approach of two aircraft.

    Both states are taken as they are (same time of validity is the caller's job: project
    with :meth:`LocalState.predict` first). Straight-line, constant-velocity model.
    """
    rx, ry, rz = other.x - own.x, other.y - own.y, other.z - own.z
    vx, vy, vz = other.ve - own.ve, other.vn - own.vn, other.vertical_speed - own.vertical_speed
    vv = vx * vx + vy * vy + vz * vz
    if vv < REL_SPEED_EPS * REL_SPEED_EPS:
        return 0.0, math.sqrt(rx * rx + ry * ry + rz * rz)
    t = -(rx * vx + ry * vy + rz * vz) / vv
    if t <= 0.0:
        return 0.0, math.sqrt(rx * rx + ry * ry + rz * rz)
    dx, dy, dz = rx + vx * t, ry + vy * t, rz + vz * t
    return t, math.sqrt(dx * dx + dy * dy + dz * dz)


def cpa_arrays(rel_pos: FloatArray, rel_vel: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Vectorised CPA from relative positions and velocities, both shaped ``(n, 3)``.

    ``rel_pos[i]`` is peer ``i`` minus own position, ``rel_vel[i]`` peer minus own velocity.
    Returns ``(tcpa, dcpa)``, each shaped ``(n,)``, with the same conventions as :func:`cpa`.
    """
    vv = np.einsum("ij,ij->i", rel_vel, rel_vel)
    rv = np.einsum("ij,ij->i", rel_pos, rel_vel)
    moving = vv >= REL_SPEED_EPS * REL_SPEED_EPS
    t = np.zeros_like(vv)
    np.divide(-rv, vv, out=t, where=moving)
    np.maximum(t, 0.0, out=t)
    closest = rel_pos + rel_vel * t[:, None]
    return t, np.sqrt(np.einsum("ij,ij->i", closest, closest))


def state_arrays(states: Sequence[LocalState]) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities of ``states`` as two ``(n, 3)`` arrays (ENU, m and m/s)."""
    n = len(states)
    pos = np.empty((n, 3))
    vel = np.empty((n, 3))
    for i, s in enumerate(states):
        sc, cc = math.sin(s.course), math.cos(s.course)
        pos[i, 0], pos[i, 1], pos[i, 2] = s.x, s.y, s.z
        vel[i, 0], vel[i, 1], vel[i, 2] = s.ground_speed * sc, s.ground_speed * cc, s.vertical_speed
    return pos, vel


def cpa_many(own: LocalState, others: Sequence[LocalState]) -> tuple[FloatArray, FloatArray]:
    """:func:`cpa` of ``own`` against each of ``others`` at once, as two ``(n,)`` arrays."""
    pos, vel = state_arrays(others)
    own_pos = np.array([own.x, own.y, own.z])
    own_vel = np.array([own.ve, own.vn, own.vertical_speed])
    return cpa_arrays(pos - own_pos, vel - own_vel)
