"""An uploaded route kept across a restart, in the supervisor's state directory.

A supervisor restarted in flight (the watchdog, a crash, a power blip) must come back flying
the route the operator uploaded, not its mission file's. So an accepted upload is written to
``uploaded-route.json`` in ``[state] dir`` (the service's ``$STATE_DIRECTORY``,
``/var/lib/uav-supervisor``), atomically: a temporary file in the same directory, written,
``fsync``-ed, renamed over the old one, and the directory ``fsync``-ed, so a power cut leaves
the old file or the new one, never half of one.

The file holds the route as the mission items a download gives (AMSL, so it does not depend
on home: :func:`supervisor.gcs.mission_items.items_of`), the route's home, and the identity
of the mission it replaced (:func:`mission_identity`: the mission file's SHA-256). At start
it is flown again only if

* it was uploaded over the same mission (a changed mission file is a new plan: the file is
  flown), and
* it still passes every check an upload passes (:func:`supervisor.gcs.mission_items
  .route_from_items`: the loader's checks, the altitude range and the current mission's
  geofence).

Otherwise, and for a file that cannot be read, is not JSON, is truncated or makes no sense:
one log line naming the file and why, a counter (``route_restore_refused``,
``route_file_corrupt``), the mission file is flown, and nothing raises. The file is left
where it is (the next accepted upload replaces it). Pure but for the file's I/O.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
from collections import Counter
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


def encode(route: Mission, identity: str) -> str:
    """The file's text for ``route``, uploaded over the mission identified by ``identity``."""
    items = [[it.frame, it.command, *map(_num, it.params), it.lat_deg, it.lon_deg, it.z]
             for it in mi.items_of(route)]
    h = route.home
    return json.dumps({"version": VERSION, "replaces": identity,
                       "home": [h.lat_deg, h.lon_deg, h.alt_m], "items": items},
                      allow_nan=False)


def decode(text: str) -> tuple[str, Home, list[mi.Item]]:
    """The identity, home and items a file's text holds; ``ValueError`` (with the reason)
    for anything that is not such a file."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not JSON (truncated?): {exc.msg} at character {exc.pos}") from exc
    if not isinstance(doc, dict) or doc.get("version") != VERSION:
        raise ValueError(f"not a version {VERSION} uploaded-route file")
    identity, home, raw = doc.get("replaces"), doc.get("home"), doc.get("items")
    if not isinstance(identity, str):
        raise ValueError("no 'replaces' (the mission it was uploaded over)")
    if not (isinstance(home, list) and len(home) == 3):
        raise ValueError("'home' is not [lat, lon, alt]")
    if not isinstance(raw, list) or not 0 < len(raw) <= mi.MAX_ITEMS:
        raise ValueError(f"'items' is not a list of 1 to {mi.MAX_ITEMS} items")
    items: list[mi.Item] = []
    for seq, row in enumerate(raw):
        if not (isinstance(row, list) and len(row) == 9):
            raise ValueError(f"items[{seq}] is not [frame, command, p1-p4, lat, lon, z]")
        frame, command = row[0], row[1]
        if not (isinstance(frame, int) and isinstance(command, int)):
            raise ValueError(f"items[{seq}]: frame and command must be integers")
        p = [_float(v) for v in row[2:]]
        items.append(mi.Item(seq, frame, command, (p[0], p[1], p[2], p[3]), p[4], p[5], p[6]))
    lat, lon, alt = (_float(v) for v in home)
    return identity, Home(lat, lon, alt), items


class RouteStore:
    """``uploaded-route.json`` in ``directory`` (see the module's docstring)."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / FILE_NAME
        self.counters: Counter[str] = Counter()

    def save(self, route: Mission, identity: str) -> str | None:
        """Keep ``route`` (accepted, uploaded over mission ``identity``) atomically; why it
        could not be kept (logged, counted ``route_not_saved``), or None once on disk."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        try:
            data = encode(route, identity).encode("utf-8")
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

    def load(self, current: Mission | None, identity: str) -> Mission | None:
        """The route kept here, if it may replace ``current`` (the mission file's mission,
        identified by ``identity``) at start; None (with one log line when there was a
        file) otherwise. Never raises."""
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            return self._corrupt(str(getattr(exc, "strerror", None) or exc))
        try:
            replaces, home, items = decode(text)
        except ValueError as exc:
            return self._corrupt(str(exc))
        if replaces != identity:
            return self._refused("it was uploaded over another mission (the mission file "
                                 "changed since)")
        problem = next((p for p in map(mi.item_problem, items) if p is not None), None)
        if problem is not None:
            return self._refused(problem[1])
        try:
            route = mi.route_from_items(items, current, home)
        except MissionFileError as exc:
            return self._refused("; ".join(p.removeprefix(f"{mi.SOURCE}: ")
                                           for p in exc.problems))
        self.counters["route_restored"] += 1
        log.warning("%s: flying the route uploaded before the restart (%d waypoints) instead "
                    "of the mission file's", self.path, len(route.waypoints))
        return route

    def _corrupt(self, why: str) -> Mission | None:
        """Log and count an unreadable file; no route (None)."""
        self.counters["route_file_corrupt"] += 1
        log.error("%s: uploaded route ignored, flying the mission file: unreadable: %s",
                  self.path, why)
        return None

    def _refused(self, why: str) -> Mission | None:
        """Log and count a kept route that may not be flown again; no route (None)."""
        self.counters["route_restore_refused"] += 1
        log.error("%s: uploaded route not flown again, flying the mission file: %s",
                  self.path, why)
        return None
