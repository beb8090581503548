"""The thesis's seven formations as templates parametrised by aircraft count and spacing.

Section 4.2 of the thesis (Figures 4.2-4.5) names them for teams of 3 and 4: line astern,
V, box, finger right and left, echelon right and left. Each template places the leader at
the origin and builds the other slots from one "step" of ``spacing`` metres (horizontal):

* astern step: straight behind, ``(-s, 0)``;
* wing step: 45 degrees behind the wing line, ``(-s cos45, +-s sin45)`` (the same bearing
  the loader gives a thesis ``distance`` triple with a non-zero steering factor).

Slots are chained where the formation is a chain (each aircraft relative to the one it keys
on), so the spec exercises ``relative_to`` a non-leader; every slot also sits
``altitude_step`` metres above (negative: below) the aircraft it is relative to. Drones are
named ``"1"``..``"N"`` with aircraft ids ``0``..``N-1``; ``"1"`` leads and succession runs
in name order. The result goes through the same validation as a file, so a spacing that
puts a slot inside someone's emergency space is rejected.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from supervisor.errors import FormationError
from supervisor.formation.spec import (
    DEFAULT_STEERING_FACTOR,
    MAX_AIRCRAFT_ID,
    OFFSET_RANGE_TOLERANCE,
    FormationSpec,
    parse_formation,
)

#: Template kinds, in the thesis's order, then the line abreast (a survey's widest swath);
#: the operator's "change formation" names one by its index here.
KINDS: tuple[str, ...] = (
    "line_astern", "v", "box", "finger_right", "finger_left", "echelon_right", "echelon_left",
    "line_abreast",
)
DEFAULT_PERSONAL_SPACE = 15.0  # m
DEFAULT_EMERGENCY_SPACE = 5.0  # m

_C45 = math.cos(math.radians(45.0))

# A slot as (drone index, index it is relative to, side): side -1 left, 0 astern, +1 right
# (at 45 degrees behind), -2 / +2 abeam on the left / right.
_Layout = list[tuple[int, int, int]]


def _line_astern(n: int) -> _Layout:
    return [(i, i - 1, 0) for i in range(1, n)]


def _echelon(side: int) -> Callable[[int], _Layout]:
    def layout(n: int) -> _Layout:
        return [(i, i - 1, side) for i in range(1, n)]
    return layout


def _v(n: int) -> _Layout:
    # 2 on the right of the leader, 3 on the left, then each further one outboard of the
    # aircraft two places ahead of it on its own side.
    out: _Layout = []
    for i in range(1, n):
        side = 1 if i % 2 == 1 else -1
        out.append((i, 0 if i <= 2 else i - 2, side))
    return out


def _line_abreast(n: int) -> _Layout:
    # The leader in the middle (it turns the formation both ways alike): 2 abeam on its right,
    # 3 on its left, then each further one abeam outboard of the one two places ahead of it.
    return [(i, 0 if i <= 2 else i - 2, 2 if i % 2 == 1 else -2) for i in range(1, n)]


def _box(n: int) -> _Layout:
    if n < 4 or n % 2:
        raise FormationError(f"box needs an even number of aircraft >= 4 (pairs one behind "
                             f"the other), got {n}")
    # The lead pair: leader and its wingman on the right; every further pair astern of the one
    # ahead of it.
    out: _Layout = [(1, 0, 1)]
    out += [(i, i - 2, 0) for i in range(2, n)]
    return out


def _finger(element_side: int) -> Callable[[int], _Layout]:
    # Finger four: wingman on one side of the leader; the element lead on the other side with
    # its wingman outboard of it. More aircraft extend the element side as an echelon.
    def layout(n: int) -> _Layout:
        if n < 3:
            raise FormationError(f"finger needs at least 3 aircraft (4 for the classic finger "
                                 f"four), got {n}")
        out: _Layout = [(1, 0, -element_side), (2, 0, element_side)]
        out += [(i, i - 1, element_side) for i in range(3, n)]
        return out
    return layout


_LAYOUTS: dict[str, Callable[[int], _Layout]] = {
    "line_astern": _line_astern,
    "v": _v,
    "box": _box,
    "finger_right": _finger(1),
    "finger_left": _finger(-1),
    "echelon_right": _echelon(1),
    "echelon_left": _echelon(-1),
    "line_abreast": _line_abreast,
}


def make_formation(kind: str, count: int, spacing: float, *, altitude_step: float = 0.0,
                   personal_space: float = DEFAULT_PERSONAL_SPACE,
                   emergency_space: float = DEFAULT_EMERGENCY_SPACE,
                   name: str | None = None) -> FormationSpec:
    """A validated formation of ``count`` aircraft of template ``kind``, ``spacing`` m apart.

    ``kind`` is one of :data:`KINDS` (``-`` may stand for ``_``). Raises
    :class:`~supervisor.errors.FormationError` for an unknown kind, a count the kind cannot
    take, or a spacing too small for the emergency spaces.
    """
    return parse_formation(json.dumps(formation_document(
        kind, count, spacing, altitude_step=altitude_step, personal_space=personal_space,
        emergency_space=emergency_space, name=name)), f"template {kind}")


def formation_document(kind: str, count: int, spacing: float, *, altitude_step: float = 0.0,
                       personal_space: float = DEFAULT_PERSONAL_SPACE,
                       emergency_space: float = DEFAULT_EMERGENCY_SPACE,
                       name: str | None = None) -> dict[str, Any]:
    """The JSON document (extended format, metres) that :func:`make_formation` validates."""
    key = kind.strip().lower().replace("-", "_")
    if key not in _LAYOUTS:
        raise FormationError(f"unknown formation kind {kind!r} (expected one of "
                             f"{', '.join(KINDS)})")
    if isinstance(count, bool) or not isinstance(count, int) or count < 2:
        raise FormationError(f"count must be an integer >= 2, got {count!r}")
    if count > MAX_AIRCRAFT_ID + 1:
        raise FormationError(f"count must be at most {MAX_AIRCRAFT_ID + 1} (4-bit aircraft "
                             f"ids), got {count}")
    for label, v in (("spacing", spacing), ("personal_space", personal_space),
                     ("emergency_space", emergency_space)):
        if not math.isfinite(v) or v < 0.0 or (label == "spacing" and v == 0.0):
            raise FormationError(f"{label} must be a finite number "
                                 f"{'> 0' if label == 'spacing' else '>= 0'}, got {v!r}")
    if not math.isfinite(altitude_step):
        raise FormationError(f"altitude_step must be finite, got {altitude_step!r}")
    layout = _LAYOUTS[key](count)
    names = [str(i + 1) for i in range(count)]
    drones = [
        {"name": names[i], "id": i, "role": "", "personal_space": personal_space,
         "emergency_space": emergency_space, "is_leader": i == 0}
        for i in range(count)
    ]
    geometry = []
    lo, hi = spacing * (1 - OFFSET_RANGE_TOLERANCE), spacing * (1 + OFFSET_RANGE_TOLERANCE)
    for who, rel, side in layout:
        if side == 0:
            along, cross = -spacing, 0.0
        elif abs(side) == 2:
            along, cross = 0.0, math.copysign(spacing, side)
        else:
            along, cross = -spacing * _C45, side * spacing * _C45
        geometry.append({
            "drone_name": names[who],
            "relative_to": names[rel],
            "offset": {"along": along, "cross": cross, "up": altitude_step},
            "distance": [altitude_step, ((side > 0) - (side < 0)) * DEFAULT_STEERING_FACTOR,
                         spacing],
            "distance_range": [lo, hi],
        })
    return {
        "name": name if name is not None else f"{key}_{count}",
        "description": f"{key.replace('_', ' ')} of {count}, {spacing:g} m spacing "
                       f"(supervisor template)",
        "units": "m",
        "has_leader": True,
        "drones": drones,
        "geometry": geometry,
        "succession": names,
    }


def shipped_formations() -> dict[str, Path]:
    """The example formation files shipped with the package, by file stem."""
    root = resources.files("supervisor") / "data" / "formations"
    return {
        Path(str(p)).stem: Path(str(p))
        for p in sorted(root.iterdir(), key=lambda p: p.name)
        if p.name.endswith(".json")
    }


def reshaped(current: FormationSpec, kind: str) -> FormationSpec:
    """``current``'s aircraft re-arranged as template ``kind`` (the operator's "change
    formation"): the same drones (names, ids, spheres), the same leader, the same spacing
    (the first slot's distance from the aircraft it keys on) and altitude step; the other
    aircraft take the template's slots in ``current``'s succession order.

    Raises :class:`~supervisor.errors.FormationError` if ``current`` has no leader or the
    template cannot take its aircraft.
    """
    lead = current.leader()
    if lead is None:
        raise FormationError(f"formation {current.name!r} has no leader to re-form around")
    slots = list(current.slots.values())
    if not slots:
        raise FormationError(f"formation {current.name!r} has no slots to take a spacing from")
    first = slots[0]
    spacing = first.distance
    order = [lead.name] + [n for n in current.succession if n != lead.name]
    order += [d.name for d in current.drones if d.name not in order]
    by_name = {d.name: d for d in current.drones}
    doc = formation_document(
        kind, len(order), spacing, altitude_step=first.up,
        personal_space=max(d.personal_space for d in current.drones),
        emergency_space=max(d.emergency_space for d in current.drones),
        name=f"{kind.strip().lower().replace('-', '_')}_{len(order)}")
    rename = {d["name"]: order[k] for k, d in enumerate(doc["drones"])}
    for d in doc["drones"]:
        own = by_name[rename[d["name"]]]
        d.update(name=own.name, id=own.aircraft_id, role=own.role,
                 personal_space=own.personal_space, emergency_space=own.emergency_space)
    for g in doc["geometry"]:
        g["drone_name"] = rename[g["drone_name"]]
        g["relative_to"] = rename[g["relative_to"]]
    doc["succession"] = [rename[n] for n in doc.get("succession", [])]
    return parse_formation(json.dumps(doc), f"{current.name} reshaped as {kind}")
