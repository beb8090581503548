"""Home kept across restarts, in the service's state directory.

Without ``aircraft.home`` or a mission, home (the local frame's origin, where a return home
goes) is the first GPS fix. A supervisor restarted in the air would take the point of the
restart for home; so the first fix is written to ``home.json`` in the state directory, and a
supervisor that starts with the autopilot *armed* (in the air, or about to fly the same
sortie) takes the stored home back instead. Disarmed, the first fix is a new home (a new
field, a new day) and replaces the stored one.

A file that cannot be read or makes no sense is not trusted (logged once, counted): the
first fix is home, as without a store.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections import Counter
from pathlib import Path

log = logging.getLogger("supervisor.home")

FILE_NAME = "home.json"
#: A stored home farther than this from the first fix is another field's (m).
MAX_HOME_DISTANCE_M = 100_000.0


class HomeStore:
    """``home.json`` in ``directory``: ``{"lat_deg": ..., "lon_deg": ..., "alt_m": ...}``."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / FILE_NAME
        self.counters: Counter[str] = Counter()

    def load(self) -> tuple[float, float, float] | None:
        """The stored home (lat deg, lon deg, alt m AMSL), None if none or not usable."""
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            home = (float(data["lat_deg"]), float(data["lon_deg"]), float(data["alt_m"]))
        except FileNotFoundError:
            return None
        except (OSError, ValueError, TypeError, KeyError) as exc:
            self.counters["home_unreadable"] += 1
            log.warning("%s: stored home not used: %s", self.path, exc)
            return None
        lat, lon, _ = home
        if not (all(math.isfinite(v) for v in home) and -90 <= lat <= 90
                and -180 <= lon <= 180):
            self.counters["home_unreadable"] += 1
            log.warning("%s: stored home not used: %r is not a position", self.path, home)
            return None
        return home

    def save(self, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """Store home (atomically: a power cut leaves the old file or the new one)."""
        tmp = self.path.with_suffix(".tmp")
        try:
            tmp.write_text(json.dumps({"lat_deg": lat_deg, "lon_deg": lon_deg,
                                       "alt_m": alt_m}), encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:
            self.counters["home_not_saved"] += 1
            log.error("%s: home not saved: %s", self.path, exc)
            return False
        return True
