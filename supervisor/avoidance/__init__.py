"""Collision avoidance: keep every aircraft out of its peers' personal and emergency space.

``cpa`` holds the closest-point-of-approach geometry, ``params`` the validated tuning and
``resolution`` the module itself (:class:`CollisionAvoidance`). See
docs/collision-avoidance.md.
"""

from supervisor.avoidance.cpa import cpa, cpa_arrays, cpa_many
from supervisor.avoidance.params import AvoidanceParams
from supervisor.avoidance.resolution import (
    URGENCY,
    VECTOR_THRESHOLD,
    AvoidanceOutput,
    CollisionAvoidance,
    Side,
    Threat,
)

__all__ = [
    "URGENCY",
    "VECTOR_THRESHOLD",
    "AvoidanceOutput",
    "AvoidanceParams",
    "CollisionAvoidance",
    "Side",
    "Threat",
    "cpa",
    "cpa_arrays",
    "cpa_many",
]
