"""The formation specification: load, validate and query a ``formation.json``.

The format is the thesis's (Listing A.1: ``name``, ``has_leader``, ``drones``, ``geometry`` with
the ``distance`` triple ``[altitude_from_leader, steering_factor, desired_distance]``) extended
with explicit slot offsets, accepted distance ranges, units, aircraft ids and a leader
succession order; ``docs/formation-format.md`` is the reference. Everything is converted to
metres at load, and every slot is resolved to an offset from the leader in the leader's frame
(``along`` + ahead, ``cross`` + right, ``up`` + above), which is what the formation controllers
consume as :class:`~supervisor.formation.geometry.SlotGeometry`.

Validation is strict and complete: broken JSON is reported as ``FILE:LINE:COL: why``; every
semantic problem is collected and reported as ``FILE: json.path: why``, one per line, so a user
fixes them all in one go. Loading never raises anything but :class:`FormationSpecError` (a
:class:`~supervisor.errors.FormationError`) for bad input.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from os import PathLike
from pathlib import Path
from typing import Any

from supervisor.errors import FormationError, os_error_text
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.joinlayer import join_layers
from supervisor.model import OFFBOARD_LOSS_ACTIONS, OffboardLoss

#: Name a slot is relative to when the formation has a virtual leader (``has_leader: false``).
VIRTUAL = "virtual"
#: The accepted distance (m) of the slot at the virtual leader itself (``with_virtual_leader``).
VIRTUAL_SLOT_TOLERANCE_M = 10.0
#: Metres per unit for the top-level ``units`` key.
UNITS: dict[str, float] = {"m": 1.0, "ft": 0.3048}
#: Highest aircraft id (the CAN peer id is 4 bits).
MAX_AIRCRAFT_ID = 15
#: Bearing of a thesis side slot behind the wing line: along = -d cos(45), cross = +-d sin(45).
SIDE_SLOT_ANGLE = math.radians(45.0)
#: The thesis ran 300..500 ft with desired 300: default range for a distance triple.
THESIS_RANGE_FACTOR = 5.0 / 3.0
#: Default accepted range for a slot given by an explicit offset only: own distance +-20 %.
OFFSET_RANGE_TOLERANCE = 0.2
#: Steering factor magnitude used when one must be made up (Listing A.1 uses 4).
DEFAULT_STEERING_FACTOR = 4.0
#: Below this cross-track offset (m) a slot counts as directly behind (steering factor 0).
_BEHIND_EPS = 1e-6

_TOP_REQUIRED = ("name", "has_leader", "drones", "geometry")
_TOP_OPTIONAL = ("units", "succession", "description")
_DRONE_REQUIRED = ("name", "personal_space", "emergency_space", "is_leader")
_DRONE_OPTIONAL = ("role", "id", "offboard_loss")
_LOSS_KEYS = ("action", "timeout_s", "loiter_radius", "loiter_direction")
#: Accepted ranges of ``offboard_loss`` values: timeout (s), loiter radius (m).
OFFBOARD_TIMEOUT_RANGE_S = (0.1, 60.0)
OFFBOARD_RADIUS_RANGE_M = (20.0, 2000.0)
_SLOT_REQUIRED = ("drone_name", "relative_to")
_SLOT_OPTIONAL = ("distance", "distance_specs", "offset", "distance_range")
_OFFSET_REQUIRED = ("along", "cross")
_OFFSET_OPTIONAL = ("up",)


class FormationSpecError(FormationError):
    """A formation file is invalid; ``problems`` holds one ``FILE: where: why`` line each.

    ``str(error)`` is all problems joined by newlines.
    """

    def __init__(self, problems: list[str], source: str) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))
        self.source = source


@dataclass(frozen=True, slots=True)
class DroneSpec:
    """One aircraft of the formation (lengths in metres).

    ``aircraft_id`` (0..15) is the CAN peer id; it defaults to the drone's position in the
    ``drones`` list. ``personal_space`` / ``emergency_space`` are the radii of the thesis's
    coordination spheres (Figure 4.6). ``offboard_loss`` is what its own autopilot does when
    its supervisor falls silent (``None``: not known; the others then track it straight on).
    """

    name: str
    aircraft_id: int
    role: str
    personal_space: float
    emergency_space: float
    is_leader: bool
    offboard_loss: OffboardLoss | None = None


@dataclass(frozen=True, slots=True)
class SlotSpec:
    """A follower's slot as written in the file, relative to ``relative_to`` (metres).

    ``along``/``cross``/``up`` is the offset from ``relative_to`` in the leader's frame.
    ``distance_min``/``distance_max`` is the accepted horizontal distance to ``relative_to``.
    ``steering_factor``/``desired_distance`` are the thesis's parameters (``desired_distance``
    is the horizontal offset length when the file gave no distance triple).
    ``explicit_offset`` tells whether the file gave ``offset`` (else it came from the triple).
    """

    drone_name: str
    relative_to: str
    along: float
    cross: float
    up: float
    distance_min: float
    distance_max: float
    steering_factor: float
    desired_distance: float
    explicit_offset: bool = field(default=False, compare=False)

    @property
    def distance(self) -> float:
        """Horizontal distance of the slot from ``relative_to`` (m)."""
        return math.hypot(self.along, self.cross)


@dataclass(frozen=True)
class FormationSpec:
    """A validated formation: drones, slots and leader succession, all in metres.

    Build one with :func:`load_formation`, :func:`parse_formation` or
    :func:`supervisor.formation.templates.make_formation`; constructing it by hand skips
    validation. ``units`` is the unit the source file was written in (values are metres).
    """

    name: str
    has_leader: bool
    drones: tuple[DroneSpec, ...]
    slots: Mapping[str, SlotSpec]
    succession: tuple[str, ...]
    units: str = "m"
    description: str = ""
    _positions: dict[str, tuple[float, float, float]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    _layers: dict[str, tuple[float, float]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    # -- queries ------------------------------------------------------------------------------

    def leader(self) -> DroneSpec | None:
        """The leader, or ``None`` when the formation has a virtual leader."""
        for d in self.drones:
            if d.is_leader:
                return d
        return None

    @property
    def leader_name(self) -> str:
        """Name of the leader, or ``"virtual"`` for a virtual leader."""
        lead = self.leader()
        return lead.name if lead is not None else VIRTUAL

    def drone(self, name: str) -> DroneSpec:
        """The drone called ``name``; ``KeyError`` if there is none."""
        for d in self.drones:
            if d.name == name:
                return d
        raise KeyError(f"formation {self.name!r} has no drone {name!r}")

    def drone_by_id(self, aircraft_id: int) -> DroneSpec | None:
        """The drone with CAN peer id ``aircraft_id``, or ``None``.

        ``None`` rather than an exception: a frame from an aircraft outside the formation is
        normal on a shared bus.
        """
        for d in self.drones:
            if d.aircraft_id == aircraft_id:
                return d
        return None

    def followers(self) -> tuple[DroneSpec, ...]:
        """Every drone that is not the leader, in file order."""
        return tuple(d for d in self.drones if not d.is_leader)

    def position(self, name: str) -> tuple[float, float, float]:
        """Resolved ``(along, cross, up)`` of drone ``name`` from the leader (m).

        The leader (or ``"virtual"``) is at the origin; chains are summed.
        """
        if name in (self.leader_name, VIRTUAL):
            return (0.0, 0.0, 0.0)
        cached = self._positions.get(name)
        if cached is not None:
            return cached
        if name not in self.slots:
            raise KeyError(f"formation {self.name!r} has no slot for {name!r}")
        along = cross = up = 0.0
        seen: set[str] = set()
        cur = name
        while cur not in (self.leader_name, VIRTUAL):
            if cur in seen:  # only possible for hand-built, unvalidated specs
                raise FormationError(f"formation {self.name!r}: cycle through {cur!r}")
            seen.add(cur)
            s = self.slots[cur]
            along, cross, up = along + s.along, cross + s.cross, up + s.up
            cur = s.relative_to
        pos = (along, cross, up)
        self._positions[name] = pos
        return pos

    def slot_geometry(self, name: str) -> SlotGeometry:
        """Where follower ``name`` belongs, as an offset from the LEADER in its frame.

        For a slot relative to another follower the offsets are summed along the chain; its
        accepted range keeps the slot's own tolerance in metres around the resolved distance,
        and its steering factor takes the side (sign) of the resolved cross offset.
        """
        if name not in self.slots:
            raise KeyError(f"formation {self.name!r} has no slot for {name!r} "
                           f"(the leader has none)")
        s = self.slots[name]
        along, cross, up = self.position(name)
        dist = math.hypot(along, cross)
        layer, merge = self.join_layer(name)
        if s.relative_to == self.leader_name:
            return SlotGeometry(along, cross, up, s.distance_min, s.distance_max,
                                s.steering_factor, s.desired_distance, layer, merge)
        own = s.distance
        dmin = max(0.0, dist - (own - s.distance_min))
        dmax = dist + (s.distance_max - own)
        return SlotGeometry(along, cross, up, dmin, dmax, _side_factor(cross, s.steering_factor),
                            dist, layer, merge)

    def join_layer(self, name: str) -> tuple[float, float]:
        """Follower ``name``'s join layer: its height above its slot and the horizontal
        distance from the slot inside which it leaves it (:mod:`.joinlayer`)."""
        if not self._layers:
            followers = [d.name for d in self.followers() if d.name in self.slots]
            positions = {n: self.position(n) for n in followers}
            positions[self.leader_name] = (0.0, 0.0, 0.0)
            radii = {d.name: d.personal_space for d in self.followers()}
            self._layers.update(join_layers(positions, followers, radii))
        return self._layers.get(name, (0.0, 0.0))

    # -- transformations -----------------------------------------------------------------------

    def with_leader(self, name: str, *, keep_old_leader: bool = False) -> FormationSpec:
        """The formation re-formed around ``name`` as leader (leader succession).

        The new leader's old slot becomes the origin; every other drone keeps its position
        relative to it (the frame's axes do not change: everyone flies the leader's heading).
        Slots relative to other followers keep their chain; slots relative to the old leader
        (or the virtual leader) are re-anchored on the new leader. The old leader is removed
        (it is lost: that is why succession happens) unless ``keep_old_leader``, in which case
        it gets a slot at its old position. The result is re-validated.
        """
        self.drone(name)  # KeyError if unknown
        if self.has_leader and name == self.leader_name:
            return self
        old = self.leader_name
        origin = self.position(name)
        doc = self.to_dict()
        slots_out: list[dict[str, Any]] = []
        for s in self.slots.values():
            if s.drone_name == name:
                continue
            if s.relative_to in (old, VIRTUAL) and not (keep_old_leader and s.relative_to == old
                                                        and self.has_leader):
                p = self.position(s.drone_name)
                slots_out.append(_reanchored(s, name, _sub(p, origin)))
            else:
                slots_out.append(_slot_dict(s))
        drones_out: list[dict[str, Any]] = []
        for d in doc["drones"]:
            if self.has_leader and d["name"] == old and not keep_old_leader:
                continue
            d = dict(d, is_leader=d["name"] == name)
            drones_out.append(d)
        if self.has_leader and keep_old_leader:
            along, cross, up = _sub((0.0, 0.0, 0.0), origin)
            dist = math.hypot(along, cross)
            slots_out.append(_slot_dict(SlotSpec(
                old, name, along, cross, up, dist * (1 - OFFSET_RANGE_TOLERANCE),
                dist * (1 + OFFSET_RANGE_TOLERANCE), _side_factor(cross, 0.0), dist, True)))
        gone = {old} if self.has_leader and not keep_old_leader else set()
        succession = [name, *(n for n in self.succession if n != name and n not in gone)]
        listed = set(succession)
        succession += [d["name"] for d in drones_out if d["name"] not in listed]
        doc.update(has_leader=True, drones=drones_out, geometry=slots_out,
                   succession=succession)
        return parse_formation(json.dumps(doc), f"{self.name} (leader {name})")

    def with_virtual_leader(self) -> FormationSpec:
        """The same formation flown around a virtual leader at the leader's place: the
        leader becomes a follower whose slot is the virtual leader itself, slots relative to
        it are relative to the virtual leader; drones, ids and positions unchanged. A
        formation that already has a virtual leader is returned as is. Re-validated."""
        if not self.has_leader:
            return self
        old = self.leader_name
        doc = self.to_dict()
        slots = [_slot_dict(replace(s, relative_to=VIRTUAL) if s.relative_to == old else s)
                 for s in self.slots.values()]
        slots.insert(0, {"drone_name": old, "relative_to": VIRTUAL,
                         "offset": {"along": 0.0, "cross": 0.0, "up": 0.0},
                         "distance_range": [0.0, VIRTUAL_SLOT_TOLERANCE_M]})
        doc.update(name=f"{self.name}_virtual", has_leader=False, geometry=slots,
                   drones=[dict(d, is_leader=False) for d in doc["drones"]])
        return parse_formation(json.dumps(doc), f"{self.name} (virtual leader)")

    def to_dict(self) -> dict[str, Any]:
        """The spec as a JSON-ready dict in the extended format (metres, explicit offsets)."""
        doc: dict[str, Any] = {"name": self.name}
        if self.description:
            doc["description"] = self.description
        doc.update({
            "units": "m",
            "has_leader": self.has_leader,
            "drones": [_drone_dict(d) for d in self.drones],
            "geometry": [_slot_dict(s) for s in self.slots.values()],
            "succession": list(self.succession),
        })
        return doc

    def to_json(self) -> str:
        """The spec as JSON text that :func:`parse_formation` reads back to an equal spec."""
        return json.dumps(self.to_dict(), indent=2) + "\n"


def _drone_dict(d: DroneSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"name": d.name, "id": d.aircraft_id, "role": d.role,
                           "personal_space": d.personal_space,
                           "emergency_space": d.emergency_space, "is_leader": d.is_leader}
    loss = d.offboard_loss
    if loss is not None:
        out["offboard_loss"] = {"action": loss.action, "timeout_s": loss.timeout_s,
                                "loiter_radius": loss.loiter_radius,
                                "loiter_direction": "cw" if loss.loiter_direction > 0 else "ccw"}
    return out


def _sub(a: tuple[float, float, float], b: tuple[float, float, float]
         ) -> tuple[float, float, float]:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _side_factor(cross: float, factor: float) -> float:
    """A steering factor whose sign says the side of ``cross`` (0: directly behind)."""
    if abs(cross) < _BEHIND_EPS:
        return 0.0
    mag = abs(factor) if factor != 0.0 else DEFAULT_STEERING_FACTOR
    return math.copysign(mag, cross)


def _reanchored(s: SlotSpec, relative_to: str, offset: tuple[float, float, float]
                ) -> dict[str, Any]:
    """Slot ``s`` as a dict, moved to ``offset`` from ``relative_to`` (same tolerance in m)."""
    along, cross, up = offset
    dist = math.hypot(along, cross)
    dmin = max(0.0, dist - (s.distance - s.distance_min))
    dmax = dist + (s.distance_max - s.distance)
    new = SlotSpec(s.drone_name, relative_to, along, cross, up, min(dmin, dist), max(dmax, dist),
                   _side_factor(cross, s.steering_factor), dist, True)
    return _slot_dict(new)


def _slot_dict(s: SlotSpec) -> dict[str, Any]:
    """A slot in the extended format: explicit offset, range, and the thesis triple."""
    out: dict[str, Any] = {
        "drone_name": s.drone_name,
        "relative_to": s.relative_to,
        "offset": {"along": s.along, "cross": s.cross, "up": s.up},
    }
    if s.desired_distance > 0.0:  # a slot straight above/below has no thesis triple
        out["distance"] = [s.up, s.steering_factor, s.desired_distance]
    out["distance_range"] = [s.distance_min, s.distance_max]
    return out


# ---------------------------------------------------------------------------------------------
# Loading


def load_formation(path: str | PathLike[str]) -> FormationSpec:
    """Read and validate the formation file at ``path``.

    Raises :class:`FormationSpecError` naming the file (and line/column or JSON path).
    """
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise FormationSpecError([f"{source}: cannot read: {os_error_text(exc)}"],
                                 source) from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        col = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        raise FormationSpecError(
            [f"{source}:{line}:{col}: not UTF-8 text (byte 0x{raw[exc.start]:02x})"], source
        ) from exc
    return parse_formation(text, source)


def parse_formation(text: str, source: str = "<string>") -> FormationSpec:
    """Parse and validate formation JSON ``text``; ``source`` names it in messages."""
    try:
        doc = json.loads(text, object_pairs_hook=_Obj.from_pairs)
    except json.JSONDecodeError as exc:
        why = f"invalid JSON: {exc.msg}{_json_hint(exc)}"
        raise FormationSpecError([f"{source}:{exc.lineno}:{exc.colno}: {why}"], source) from exc
    except RecursionError as exc:
        raise FormationSpecError([f"{source}: invalid JSON: nested too deeply"], source) from exc
    return _Validator(source).run(doc)


def _json_hint(exc: json.JSONDecodeError) -> str:
    """A plain-words guess at the usual cause of a JSON syntax error."""
    doc, pos = exc.doc, exc.pos
    prev = doc[:pos].rstrip()
    if exc.msg.startswith("Expecting property name") and pos < len(doc) and doc[pos] == "}" \
            and prev.endswith(","):
        return " (trailing comma before '}')"
    if exc.msg == "Expecting value" and pos < len(doc) and doc[pos] == "]" and prev.endswith(","):
        return " (trailing comma before ']')"
    if exc.msg.startswith("Expecting ',' delimiter"):
        return " (missing comma after the previous item?)"
    return ""


class _Obj(dict[str, Any]):
    """A JSON object that remembers keys given more than once (JSON would keep the last)."""

    duplicates: list[str]

    @classmethod
    def from_pairs(cls, pairs: list[tuple[str, Any]]) -> _Obj:
        obj = cls()
        obj.duplicates = []
        for k, v in pairs:
            if k in obj:
                obj.duplicates.append(k)
            obj[k] = v
        return obj


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _fmt(v: float) -> str:
    return f"{v:.6g}"


class _Validator:
    """Walks a parsed document, collecting every problem before giving up."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.problems: list[str] = []
        self.scale = 1.0
        self.unit = "m"
        self.mentioned: set[str] = set()  # drones with a geometry entry, valid or not

    def err(self, path: str, why: str) -> None:
        self.problems.append(f"{self.source}: {path or '(top level)'}: {why}")

    def fail(self) -> FormationSpecError:
        return FormationSpecError(self.problems, self.source)

    # -- generic helpers -------------------------------------------------------------------

    def obj(self, value: Any, path: str, required: Iterable[str], optional: Iterable[str]
            ) -> dict[str, Any] | None:
        if not isinstance(value, dict):
            self.err(path, f"must be an object, got {_kind(value)}")
            return None
        req, opt = tuple(required), tuple(optional)
        for k in getattr(value, "duplicates", []):
            self.err(_join(path, k), "key given more than once")
        for k in value:
            if k not in req and k not in opt:
                self.err(_join(path, k), "unknown key (expected "
                         + ", ".join(f'"{x}"' for x in (*req, *opt)) + ")")
        for k in req:
            if k not in value:
                self.err(path, f'missing key "{k}"')
        return value

    def string(self, d: dict[str, Any], key: str, path: str, *, default: str | None = None
               ) -> str | None:
        if key not in d:
            return default
        v = d[key]
        p = _join(path, key)
        if not isinstance(v, str):
            self.err(p, f"must be a string, got {_kind(v)}")
            return None
        if not v.strip():
            self.err(p, "must not be empty")
            return None
        return v

    def boolean(self, d: dict[str, Any], key: str, path: str) -> bool | None:
        if key not in d:
            return None
        v = d[key]
        if not isinstance(v, bool):
            self.err(_join(path, key), f"must be true or false, got {_kind(v)}")
            return None
        return v

    def number(self, v: Any, path: str, *, nonneg: bool = False, positive: bool = False
               ) -> float | None:
        if not _is_num(v):
            self.err(path, f"must be a number, got {_kind(v)}")
            return None
        f = float(v)
        if not math.isfinite(f):
            self.err(path, f"must be finite, got {v}")
            return None
        if positive and f <= 0.0:
            self.err(path, f"must be > 0, got {_fmt(f)}")
            return None
        if nonneg and f < 0.0:
            self.err(path, f"must be >= 0, got {_fmt(f)}")
            return None
        return f

    # -- the document --------------------------------------------------------------------------

    def run(self, doc: Any) -> FormationSpec:
        top = self.obj(doc, "", _TOP_REQUIRED, _TOP_OPTIONAL)
        if top is None:
            raise self.fail()
        units = top.get("units", "m")
        if units in UNITS:
            self.unit, self.scale = units, UNITS[units]
        else:
            self.err("units", f'must be one of {", ".join(map(repr, UNITS))}, got {units!r}')
        name = self.string(top, "name", "") or ""
        description = self.string(top, "description", "", default="") or ""
        has_leader = self.boolean(top, "has_leader", "")
        drones = self.drones(top.get("drones"), "drones" in top)
        names = {d.name for d, _ in drones}
        slots = self.geometry(top.get("geometry"), "geometry" in top, names, has_leader)
        self.check_structure(drones, slots, has_leader)
        succession = self.succession(top, drones, has_leader)
        if self.problems:
            raise self.fail()
        spec = FormationSpec(
            name=name, has_leader=bool(has_leader), drones=tuple(d for d, _ in drones),
            slots={s.drone_name: s for s, _ in slots}, succession=tuple(succession),
            units=self.unit, description=description,
        )
        self.check_spacing(spec, {s.drone_name: p for s, p in slots})
        if self.problems:
            raise self.fail()
        return spec

    def drones(self, value: Any, present: bool) -> list[tuple[DroneSpec, str]]:
        out: list[tuple[DroneSpec, str]] = []
        if not present:
            return out
        if not isinstance(value, list):
            self.err("drones", f"must be a list, got {_kind(value)}")
            return out
        if not value:
            self.err("drones", "must list at least one drone")
        seen_names: dict[str, str] = {}
        seen_ids: dict[int, str] = {}
        for i, item in enumerate(value):
            path = f"drones[{i}]"
            d = self.obj(item, path, _DRONE_REQUIRED, _DRONE_OPTIONAL)
            if d is None:
                continue
            n_bad = len(self.problems)
            name = self.string(d, "name", path)
            role = self.string(d, "role", path, default="") if d.get("role") != "" else ""
            ps = self.number(d["personal_space"], f"{path}.personal_space", nonneg=True) \
                if "personal_space" in d else None
            es = self.number(d["emergency_space"], f"{path}.emergency_space", nonneg=True) \
                if "emergency_space" in d else None
            is_leader = self.boolean(d, "is_leader", path)
            aid: int | None = i
            if "id" in d:
                v = d["id"]
                if not isinstance(v, int) or isinstance(v, bool) \
                        or not 0 <= v <= MAX_AIRCRAFT_ID:
                    self.err(f"{path}.id", f"must be an integer 0..{MAX_AIRCRAFT_ID} "
                             f"(the CAN peer id), got {v!r}")
                    aid = None
                else:
                    aid = v
            elif i > MAX_AIRCRAFT_ID:
                self.err(path, f"needs an explicit \"id\": default ids (list position) only go "
                         f"to {MAX_AIRCRAFT_ID}")
                aid = None
            if name is not None:
                if name == VIRTUAL:
                    self.err(f"{path}.name", f'"{VIRTUAL}" is reserved for the virtual leader')
                elif name in seen_names:
                    self.err(f"{path}.name", f"duplicate drone name {name!r} "
                             f"(also {seen_names[name]})")
                else:
                    seen_names[name] = path
            if aid is not None:
                if aid in seen_ids:
                    self.err(f"{path}.id" if "id" in d else path,
                             f"duplicate aircraft id {aid} (also {seen_ids[aid]})")
                else:
                    seen_ids[aid] = path
            if ps is not None and es is not None and es > ps:
                self.err(f"{path}.emergency_space", f"emergency space ({_fmt(es)} {self.unit}) "
                         f"must not exceed personal space ({_fmt(ps)} {self.unit})")
            loss = self.offboard_loss(d["offboard_loss"], f"{path}.offboard_loss") \
                if "offboard_loss" in d else None
            if len(self.problems) == n_bad and name is not None and ps is not None \
                    and es is not None and is_leader is not None and aid is not None:
                out.append((DroneSpec(name, aid, role or "", ps * self.scale, es * self.scale,
                                      is_leader, loss), path))
            elif name is not None and name != VIRTUAL:
                # keep the name known so references to it are not reported as unknown
                out.append((DroneSpec(name, -1, "", 0.0, 0.0, bool(is_leader)), path))
        return out

    def offboard_loss(self, value: Any, path: str) -> OffboardLoss | None:
        """A drone's ``offboard_loss`` object: its autopilot's command-timeout action."""
        d = self.obj(value, path, ("action",), _LOSS_KEYS[1:])
        if d is None:
            return None
        n_bad = len(self.problems)
        action = self.string(d, "action", path)
        if action is not None and action not in OFFBOARD_LOSS_ACTIONS:
            self.err(f"{path}.action", f"must be one of {', '.join(OFFBOARD_LOSS_ACTIONS)}, "
                     f"got {action!r}")
        default = OffboardLoss()
        timeout = default.timeout_s
        if "timeout_s" in d:
            v = self.number(d["timeout_s"], f"{path}.timeout_s", positive=True)
            lo, hi = OFFBOARD_TIMEOUT_RANGE_S
            if v is not None and not lo <= v <= hi:
                self.err(f"{path}.timeout_s", f"must be {_fmt(lo)}..{_fmt(hi)} s, got {_fmt(v)}")
            timeout = v if v is not None else timeout
        radius = default.loiter_radius
        if "loiter_radius" in d:
            v = self.number(d["loiter_radius"], f"{path}.loiter_radius", positive=True)
            lo, hi = OFFBOARD_RADIUS_RANGE_M
            if v is not None and not lo <= v * self.scale <= hi:
                self.err(f"{path}.loiter_radius", f"must be {_fmt(lo)}..{_fmt(hi)} m, "
                         f"got {_fmt(v)} {self.unit}")
            radius = v * self.scale if v is not None else radius
        direction = 1
        if "loiter_direction" in d:
            raw = d["loiter_direction"]
            if raw not in ("cw", "ccw"):
                self.err(f"{path}.loiter_direction", f'must be "cw" or "ccw", got {raw!r}')
            direction = -1 if raw == "ccw" else 1
        if len(self.problems) != n_bad or action is None:
            return None
        return OffboardLoss(action, timeout, radius, direction)

    def geometry(self, value: Any, present: bool, names: set[str], has_leader: bool | None
                 ) -> list[tuple[SlotSpec, str]]:
        out: list[tuple[SlotSpec, str]] = []
        if not present:
            return out
        if not isinstance(value, list):
            self.err("geometry", f"must be a list, got {_kind(value)}")
            return out
        for i, item in enumerate(value):
            path = f"geometry[{i}]"
            g = self.obj(item, path, _SLOT_REQUIRED, _SLOT_OPTIONAL)
            if g is None:
                continue
            n_bad = len(self.problems)
            who = self.string(g, "drone_name", path)
            rel = self.string(g, "relative_to", path)
            if who is not None:
                self.mentioned.add(who)
            if who is not None and who not in names:
                self.err(f"{path}.drone_name", f"unknown drone {who!r}")
            if rel is not None and rel not in names:
                if rel == VIRTUAL and has_leader is True:
                    self.err(f"{path}.relative_to", f'"{VIRTUAL}" is only for formations with '
                             f'"has_leader": false')
                elif rel != VIRTUAL:
                    self.err(f"{path}.relative_to", f"unknown drone {rel!r}")
            if who is not None and who == rel:
                self.err(f"{path}.relative_to", f"drone {who!r} cannot be relative to itself")
            triple = self.triple(g, path)
            offset = self.offset(g, path)
            if "distance" not in g and "offset" not in g:
                self.err(path, 'needs "distance" [altitude_from_leader, steering_factor, '
                         'desired_distance] or "offset" {along, cross, up}')
            if "distance_specs" in g:
                ds = g["distance_specs"]
                if not (isinstance(ds, list) and len(ds) == 3
                        and all(isinstance(x, str) for x in ds)):
                    self.err(f"{path}.distance_specs", "must be a list of 3 strings (it only "
                             "names the fields of \"distance\")")
            rng = self.range(g, path)
            if len(self.problems) != n_bad or who is None or rel is None:
                continue
            if offset is not None:
                along, cross, up = offset
            elif triple is not None:
                along, cross, up = _triple_offset(*triple)
            else:
                continue
            dist = math.hypot(along, cross)
            if triple is not None:
                factor, desired = triple[1], triple[2]
            else:
                factor, desired = _side_factor(cross, 0.0), dist
            if rng is None:
                if offset is None:
                    rng = (dist, dist * THESIS_RANGE_FACTOR)
                else:
                    rng = (dist * (1 - OFFSET_RANGE_TOLERANCE), dist * (1 + OFFSET_RANGE_TOLERANCE))
            elif not rng[0] - 1e-9 <= dist <= rng[1] + 1e-9:
                self.err(f"{path}.distance_range",
                         f"[{_fmt(rng[0] / self.scale)}, {_fmt(rng[1] / self.scale)}] "
                         f"{self.unit} does not contain the slot's own distance "
                         f"{_fmt(dist / self.scale)} {self.unit}")
                continue
            out.append((SlotSpec(who, rel, along, cross, up, rng[0], rng[1], factor, desired,
                                 offset is not None), path))
        return out

    def triple(self, g: dict[str, Any], path: str) -> tuple[float, float, float] | None:
        if "distance" not in g:
            return None
        v, p = g["distance"], f"{path}.distance"
        if not isinstance(v, list) or len(v) != 3:
            self.err(p, "must be [altitude_from_leader, steering_factor, desired_distance], "
                     f"got {_kind(v)}" + (f" of {len(v)}" if isinstance(v, list) else ""))
            return None
        alt = self.number(v[0], f"{p}[0]")
        factor = self.number(v[1], f"{p}[1]")
        dist = self.number(v[2], f"{p}[2]", positive=True)
        if alt is None or factor is None or dist is None:
            return None
        return alt * self.scale, factor, dist * self.scale

    def offset(self, g: dict[str, Any], path: str) -> tuple[float, float, float] | None:
        if "offset" not in g:
            return None
        p = f"{path}.offset"
        o = self.obj(g["offset"], p, _OFFSET_REQUIRED, _OFFSET_OPTIONAL)
        if o is None:
            return None
        vals = [self.number(o[k], f"{p}.{k}") if k in o else None for k in ("along", "cross")]
        up = self.number(o["up"], f"{p}.up") if "up" in o else 0.0
        if vals[0] is None or vals[1] is None or up is None:
            return None
        return vals[0] * self.scale, vals[1] * self.scale, up * self.scale

    def range(self, g: dict[str, Any], path: str) -> tuple[float, float] | None:
        if "distance_range" not in g:
            return None
        v, p = g["distance_range"], f"{path}.distance_range"
        if not isinstance(v, list) or len(v) != 2:
            self.err(p, f"must be [min, max], got {_kind(v)}")
            return None
        lo = self.number(v[0], f"{p}[0]", nonneg=True)
        hi = self.number(v[1], f"{p}[1]", nonneg=True)
        if lo is None or hi is None:
            return None
        if lo > hi:
            self.err(p, f"min {_fmt(lo)} is greater than max {_fmt(hi)}")
            return None
        return lo * self.scale, hi * self.scale

    def check_structure(self, drones: list[tuple[DroneSpec, str]],
                        slots: list[tuple[SlotSpec, str]], has_leader: bool | None) -> None:
        leaders = [(d, p) for d, p in drones if d.is_leader]
        if has_leader is True and not leaders and drones:
            self.err("drones", '"has_leader" is true but no drone has "is_leader": true')
        if has_leader is True and len(leaders) > 1:
            self.err("drones", "more than one leader: "
                     + ", ".join(f"{d.name!r} ({p})" for d, p in leaders))
        if has_leader is False:
            for d, p in leaders:
                self.err(f"{p}.is_leader", f'"has_leader" is false (virtual leader) but drone '
                         f"{d.name!r} is a leader")
        by_drone: dict[str, str] = {}
        for s, p in slots:
            if s.drone_name in by_drone:
                self.err(f"{p}.drone_name", f"second slot for drone {s.drone_name!r} "
                         f"(also {by_drone[s.drone_name]})")
            else:
                by_drone[s.drone_name] = p
        for d, p in drones:
            if d.is_leader and d.name in by_drone:
                self.err(by_drone[d.name], f"the leader {d.name!r} must not have a slot")
            if not d.is_leader and d.name not in self.mentioned and d.aircraft_id >= 0:
                self.err(p, f"follower {d.name!r} has no slot in \"geometry\"")
        # cycles in relative_to chains
        parent = {s.drone_name: s.relative_to for s, _ in slots}
        reported: set[frozenset[str]] = set()
        for start in parent:
            chain = [start]
            cur = parent[start]
            while cur in parent and cur not in chain:
                chain.append(cur)
                cur = parent[cur]
            if cur in chain:
                cycle = chain[chain.index(cur):]
                key = frozenset(cycle)
                if key not in reported and len(cycle) > 1:
                    reported.add(key)
                    self.err(f"{by_drone[cycle[0]]}.relative_to", "cycle in relative_to: "
                             + " -> ".join(repr(n) for n in [*cycle, cur]))

    def succession(self, top: dict[str, Any], drones: list[tuple[DroneSpec, str]],
                   has_leader: bool | None) -> list[str]:
        names = [d.name for d, _ in drones]
        lead = [d.name for d, _ in drones if d.is_leader]
        default = lead[:1] + [n for n in names if n not in lead[:1]]
        if "succession" not in top:
            return default
        v = top["succession"]
        if not isinstance(v, list) or not v:
            self.err("succession", f"must be a non-empty list of drone names, got {_kind(v)}")
            return default
        seen: set[str] = set()
        out: list[str] = []
        for i, n in enumerate(v):
            p = f"succession[{i}]"
            if not isinstance(n, str):
                self.err(p, f"must be a drone name, got {_kind(n)}")
            elif n not in names:
                self.err(p, f"unknown drone {n!r}")
            elif n in seen:
                self.err(p, f"drone {n!r} listed twice")
            else:
                seen.add(n)
                out.append(n)
        if has_leader and len(lead) == 1 and out and out[0] != lead[0]:
            self.err("succession[0]", f"must be the leader {lead[0]!r}, got {out[0]!r}")
        return out

    def check_spacing(self, spec: FormationSpec, paths: dict[str, str]) -> None:
        """No resolved slot may lie inside another drone's emergency space."""
        placed = [d for d in spec.drones if d.is_leader or d.name in spec.slots]
        pos = {d.name: spec.position(d.name) for d in placed}
        for i, a in enumerate(placed):
            for b in placed[i + 1:]:
                gap = math.dist(pos[a.name], pos[b.name])
                limit = max(a.emergency_space, b.emergency_space)
                if gap < limit:
                    owner = a if a.emergency_space >= b.emergency_space else b
                    other = b if owner is a else a
                    where = paths.get(other.name) or paths.get(owner.name) or "geometry"
                    self.err(where, f"slot of {other.name!r} is {gap:.2f} m from "
                             f"{owner.name!r}, inside the emergency space ({_fmt(limit)} m) "
                             f"of {owner.name!r}")


def _triple_offset(altitude: float, factor: float, dist: float) -> tuple[float, float, float]:
    """The thesis triple as an offset: right/left at 45 deg behind the wing line, or astern."""
    if factor == 0.0:
        return (-dist, 0.0, altitude)
    side = math.copysign(1.0, factor)
    return (-dist * math.cos(SIDE_SLOT_ANGLE), side * dist * math.sin(SIDE_SLOT_ANGLE), altitude)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, str):
        return f"the string {v!r}"
    if _is_num(v):
        return f"the number {v}"
    return type(v).__name__
