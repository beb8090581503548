"""The geometry of one slot, as the formation flight module needs it.

Shared between the formation spec loader (which produces it) and the formation controllers
(which consume it), so neither depends on the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SlotGeometry:
    """Where a follower belongs, in the leader's frame (metres).

    ``along`` is positive ahead of the leader, ``cross`` positive to the leader's right,
    ``up`` positive above. ``distance_min``/``distance_max`` is the accepted range of distance
    to the leader (the thesis's "configured range of accepted distances"); inside it and on the
    right side, the thesis algorithm is in maintain mode. ``steering_factor`` and
    ``desired_distance`` are the thesis's own parameters (Listing A.1), used by the ``thesis``
    algorithm only.

    ``join_layer`` is the height (m, from the slot) of this follower's *join layer*: where it
    flies while it is away from its slot, so that a follower rejoining across the formation
    passes above its neighbours' slots (and the other joiners' layers) instead of through
    them. ``join_merge`` is the horizontal distance (m) from the slot inside which it leaves
    the layer for the slot's own height (blended out between twice that and that). Both 0:
    no join layer.
    """

    along: float
    cross: float
    up: float
    distance_min: float
    distance_max: float
    steering_factor: float = 0.0
    desired_distance: float = 0.0
    join_layer: float = 0.0
    join_merge: float = 0.0

    @property
    def horizontal_distance(self) -> float:
        """Horizontal distance of the slot from the leader (m)."""
        return math.hypot(self.along, self.cross)
