"""Join layers: the heights at which followers fly while they are away from their slots.

A follower rejoining its slot from the wrong side of the formation (after a blackout, a
split, a dead supervisor) crosses its neighbours' slots at their height; the bench's
closest flights were all such crossings (10.5-11.4 m against 10 m of emergency space),
and a neighbour whose supervisor is dead is not even where the others track it. Air
traffic control keeps joining traffic off the occupied levels; so does this. Each follower
has its own layer above every slot of the formation (one or two personal-space radii above
the highest slot, alternating in file order, so two joiners are a radius apart too), and
leaves it for its slot's height only when it is horizontally closer to its slot than to any
other (:func:`join_layers`' merge distance). Above, not below: the formation's altitude is
the operator's, and nothing below it is known to be clear of the ground.

Pure: positions in, heights out, the same on every aircraft (every aircraft has the same
formation file).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

#: The smallest merge distance (m): slots closer together than a personal-space radius
#: (which the pre-flight check refuses anyway) still merge onto their height.
MIN_MERGE_M = 2.0
#: How far (m) a layer stays inside the altitude band (:func:`layer_band`): the autopilot's
#: altitude hold overshoots a few metres in a climb or descent.
LAYER_BAND_MARGIN_M = 5.0


def join_layers(positions: Mapping[str, tuple[float, float, float]],
                followers: Sequence[str], personal_space: Mapping[str, float]
                ) -> dict[str, tuple[float, float]]:
    """``(layer, merge)`` for each follower: its layer's height above its own slot (m) and
    the horizontal distance from its slot (m) inside which it leaves the layer.

    ``positions`` holds every drone's ``(along, cross, up)`` from the leader (the leader,
    real or virtual, at the origin and included); ``followers`` is the followers in file
    order; ``personal_space`` their radii. The merge distance is half of the distance to the
    nearest other position less a personal-space radius (at least :data:`MIN_MERGE_M`): a
    follower is then on its full layer (at least twice the merge distance from its slot)
    wherever it can be within personal space of another slot horizontally, and at its
    slot's height (within the merge distance) only where it is more than halfway between
    a radius and the nearest distance from every other. (The nearest distance less a
    radius, tried first, let a follower rejoining 30 m slots come down beside its leader:
    campaign run 203, 15.7 m.)
    """
    top = max((p[2] for p in positions.values()), default=0.0)
    bottom = min((p[2] for p in positions.values()), default=0.0)
    out: dict[str, tuple[float, float]] = {}
    for k, name in enumerate(followers):
        a, c, u = positions[name]
        radius = personal_space[name]
        nearest = min((math.hypot(a - o[0], c - o[1]) for n, o in positions.items()
                       if n != name), default=math.inf)
        if not (math.isfinite(nearest) and radius > 0.0):
            out[name] = (0.0, 0.0)
            continue
        layer = (top + radius if k % 2 == 0 else bottom - radius) - u
        merge = max(0.5 * (nearest - radius), MIN_MERGE_M)
        out[name] = (layer, merge)
    return out


def layer_altitude(altitude: float, offset: float, band: tuple[float, float]) -> float:
    """``altitude`` moved by ``offset`` towards a layer, but not past the band ``(low,
    high)`` (local ``z``, m): the band limits only the move, so an ``altitude`` already
    outside it stays where it is (the slot, or the formation's altitude, is not this
    module's to change)."""
    low, high = band
    target = altitude + offset
    if offset < 0.0:
        return max(target, min(altitude, low))
    return min(target, max(altitude, high))


def layer_band(low: float | None, high: float | None) -> tuple[float, float]:
    """The band a layer may use between the altitudes ``low`` and ``high`` (local ``z``, m;
    None: no limit): :data:`LAYER_BAND_MARGIN_M` inside each."""
    return (-math.inf if low is None else low + LAYER_BAND_MARGIN_M,
            math.inf if high is None else high - LAYER_BAND_MARGIN_M)
