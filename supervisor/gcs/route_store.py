"""Uploads kept across a restart, in the supervisor's state directory.

A supervisor restarted in flight (the watchdog, a crash, a power blip) must come back flying
the route the operator uploaded, inside the fence the operator uploaded, not its mission
file's. So every accepted upload (route, fence, rally points) is written to
``uploaded-route.json`` in ``[state] dir`` (the service's ``$STATE_DIRECTORY``,
``/var/lib/uav-supervisor``), atomically: a temporary file in the same directory, written,
``fsync``-ed, renamed over the old one, and the directory ``fsync``-ed, so a power cut leaves
the old file or the new one, never half of one.

The file holds each part uploaded since the mission file was loaded as the mission items a
download gives (the route AMSL, so it does not depend on home:
:func:`supervisor.gcs.mission_items.items_of`, ``fence_items``, ``rally_items``), home, and
the identity of the mission they replaced (:func:`mission_identity`: the mission file's
SHA-256). At start they are flown again only if

* they were uploaded over the same mission (a changed mission file is a new plan: the file
  is flown), and
* they still pass every check their uploads passed (:func:`restore`: the loader's checks,
  the altitude range, the fence with home and the route inside it, the rally points inside
  the fence).

Otherwise, and for a file that cannot be read, is not JSON, is truncated or makes no sense:
one log line naming the file and why, a counter (``route_restore_refused``,
``route_file_corrupt``), the mission file is flown whole (all or nothing: a kept route
without the fence it was checked against is not flown), and nothing raises. The file is
left where it is (the next accepted upload replaces it). Pure but for the file's I/O.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from supervisor.gcs import mission_items as mi
from supervisor.navigation.plan import Home, Mission, MissionFileError

log = logging.getLogger("supervisor.gcs")

FILE_NAME = "uploaded-route.json"
VERSION = 1


def mission_identity(mission: Mission | None, path: Path | None = None) -> str:
    """What identifies the mission an upload replaces: ``sha256:HEX`` of the mission file's
    bytes (``path``), else of the mission's ``repr`` (a mission given directly, as on the
    bench), ``none`` without a mission."""
    if path is not None:
        try:
            return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError:
            pass  # the file was read at start; if it went, the mission itself identifies
    if mission is None:
        return "none"
    return "sha256-repr:" + hashlib.sha256(repr(mission).encode("utf-8")).hexdigest()


def _num(v: float) -> float | None:
    """A float for JSON (NaN, which items use for "unset", as null)."""
    return None if math.isnan(v) else v


def _float(v: Any) -> float:
    """A number back from JSON (null: NaN); anything else raises ``ValueError``."""
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{v!r} is not a number")
    return float(v)


#: The parts of a mission an upload may replace, as the file names them.
PARTS = ("route", "fence", "rally")


def _rows(items: list[mi.Item]) -> list[list[Any]]:
    return [[it.frame, it.command, *map(_num, it.params), it.lat_deg, it.lon_deg, it.z]
            for it in items]


def encode(mission: Mission, identity: str, parts: frozenset[str]) -> str:
    """The file's text for the ``parts`` (of ``PARTS``) of ``mission`` that were uploaded
    over the mission identified by ``identity``, each as the items a download gives."""
    out: dict[str, Any] = {"version": VERSION, "replaces": identity,
                           "home": [mission.home.lat_deg, mission.home.lon_deg,
                                    mission.home.alt_m]}
    out["route"] = _rows(mi.items_of(mission)) if "route" in parts else None
    out["fence"] = _rows(mi.fence_items(mission)) if "fence" in parts else None
    out["rally"] = _rows(mi.rally_items(mission, mission.home)) if "rally" in parts else None
    return json.dumps(out, allow_nan=False)


def _items(raw: Any, name: str) -> list[mi.Item] | None:
    """The items of part ``name`` of a file (None: not uploaded); ``ValueError`` else."""
    if raw is None:
        return None
    if not isinstance(raw, list) or not 0 < len(raw) <= mi.MAX_ITEMS:
        raise ValueError(f"'{name}' is not a list of 1 to {mi.MAX_ITEMS} items")
    items: list[mi.Item] = []
    for seq, row in enumerate(raw):
        if not (isinstance(row, list) and len(row) == 9):
            raise ValueError(f"{name}[{seq}] is not [frame, command, p1-p4, lat, lon, z]")
        frame, command = row[0], row[1]
        if not (isinstance(frame, int) and isinstance(command, int)):
            raise ValueError(f"{name}[{seq}]: frame and command must be integers")
        p = [_float(v) for v in row[2:]]
        items.append(mi.Item(seq, frame, command, (p[0], p[1], p[2], p[3]), p[4], p[5], p[6]))
    return items


@dataclass(frozen=True)
class Kept:
    """What a file holds: the mission it replaced, home, and the items of each part
    uploaded (None: that part is the mission file's)."""

    replaces: str
    home: Home
    route: list[mi.Item] | None
    fence: list[mi.Item] | None
    rally: list[mi.Item] | None

    @property
    def parts(self) -> frozenset[str]:
        """The parts uploaded."""
        return frozenset(n for n in PARTS if getattr(self, n) is not None)


def decode(text: str) -> Kept:
    """What a file's text holds; ``ValueError`` (with the reason) for anything that is not
    such a file."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not JSON (truncated?): {exc.msg} at character {exc.pos}") from exc
    if not isinstance(doc, dict) or doc.get("version") != VERSION:
        raise ValueError(f"not a version {VERSION} uploaded-route file")
    identity, home = doc.get("replaces"), doc.get("home")
    if not isinstance(identity, str):
        raise ValueError("no 'replaces' (the mission it was uploaded over)")
    if not (isinstance(home, list) and len(home) == 3):
        raise ValueError("'home' is not [lat, lon, alt]")
    lat, lon, alt = (_float(v) for v in home)
    kept = Kept(identity, Home(lat, lon, alt), *(_items(doc.get(n), n) for n in PARTS))
    if not kept.parts:
        raise ValueError("no route, fence or rally points in it")
    return kept


def restore(kept: Kept, current: Mission | None) -> Mission:
    """``current`` with the parts ``kept`` holds, checked exactly as their uploads were:
    the fence (a simple polygon with home and the route flown inside it), the route (the
    loader's checks, the altitude range, inside the fence), the rally points (inside the
    fence, above home). Raises :class:`MissionFileError`."""
    items = [it for part in (kept.route, kept.fence, kept.rally) if part for it in part]
    problem = next((p for p in map(mi.item_problem, items) if p is not None), None)
    if problem is not None:
        raise MissionFileError([problem[1]])
    if current is None and kept.route is None:
        raise MissionFileError(["a fence or rally points without a mission to hold them"])
    base = current
    if kept.fence is not None:
        assert current is not None  # (a fence upload needs a mission)
        base = replace(current, geofence=mi.fence_spec(kept.fence, current))
    mission = mi.route_from_items(kept.route, base, kept.home) if kept.route else base
    assert mission is not None
    if kept.fence is not None and mission.geofence is not None:
        mi.check_fence(mission.geofence, mission)
    if kept.rally is not None:
        mission = replace(mission, rally_points=mi.rally_from_items(kept.rally, mission,
                                                                    mission.home))
    return mission


class RouteStore:
    """``uploaded-route.json`` in ``directory`` (see the module's docstring)."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / FILE_NAME
        self.counters: Counter[str] = Counter()

    def save(self, mission: Mission, identity: str, parts: frozenset[str]) -> str | None:
        """Keep the ``parts`` of ``mission`` uploaded over the mission ``identity``
        (accepted) atomically; why they could not be kept (logged, counted
        ``route_not_saved``), or None once on disk."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            data = encode(mission, identity, parts).encode("utf-8")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o640)
            try:
                os.write(fd, data)
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self.path)
            dfd = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)  # the rename itself survives a power cut
            finally:
                os.close(dfd)
        except (OSError, ValueError) as exc:
            self.counters["route_not_saved"] += 1
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            log.error("%s: uploaded route not saved (lost at a restart): %s", self.path, why)
            return f"not kept across a restart: {why}"
        self.counters["route_saved"] += 1
        return None

    def load(self, current: Mission | None,
             identity: str) -> tuple[Mission, frozenset[str]] | None:
        """The mission with the parts kept here, if they may replace ``current``'s (the
        mission file's, identified by ``identity``) at start, and which parts they are; None
        (with one log line when there was a file) otherwise. Never raises."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            return self._corrupt(str(getattr(exc, "strerror", None) or exc))
        try:
            kept = decode(text)
        except ValueError as exc:
            return self._corrupt(str(exc))
        what = " and ".join(p if p != "rally" else "rally points" for p in PARTS
                            if p in kept.parts)
        if kept.replaces != identity:
            return self._refused(f"{what}: uploaded over another mission (the mission file "
                                 "changed since)")
        try:
            mission = restore(kept, current)
        except MissionFileError as exc:
            why = "; ".join(exc.problems)
            for src in (mi.SOURCE, mi.FENCE_SOURCE, mi.RALLY_SOURCE):
                why = why.replace(f"{src}: ", "")
            return self._refused(f"{what}: {why}")
        self.counters["route_restored"] += 1
        log.warning("%s: flying the %s uploaded before the restart instead of the mission "
                    "file's (%d waypoints)", self.path, what, len(mission.waypoints))
        return mission, kept.parts

    def _corrupt(self, why: str) -> tuple[Mission, frozenset[str]] | None:
        """Log and count an unreadable file; no route (None)."""
        self.counters["route_file_corrupt"] += 1
        log.error("%s: uploaded route ignored, flying the mission file: unreadable: %s",
                  self.path, why)
        return None

    def _refused(self, why: str) -> tuple[Mission, frozenset[str]] | None:
        """Log and count a kept route that may not be flown again; no route (None)."""
        self.counters["route_restore_refused"] += 1
        log.error("%s: uploaded route not flown again, flying the mission file: %s",
                  self.path, why)
        return None
