"""Which formation and mission an aircraft flies, as two short hashes, and the peers that fly
others.

Every supervisor broadcasts the identity of the configuration it was started with
(``SUP_OwnConfig``: 24 bits of SHA-256 of the formation and of the mission), and the radio
relays its peers' (``RADIO_PeerConfig<kk>``). A follower whose leader flies another formation
or mission file (a bundle left from an earlier deployment, a file edited on one aircraft)
would fly a slot the others do not keep clear: the supervisor reports it (the
``config_mismatch`` fault, one log line per change) and the shipped rule
``config-mismatch-no-join`` keeps such a follower out of the formation.

The hashes are of the parsed formation and mission in a canonical form (sorted JSON of their
fields), not of the files' bytes: two files that differ only in comments, layout or units
fly the same and hash the same. Cosmetic fields (the formation's description, the mission's
name, source and import notes) are left out. The hash is of what was deployed: an operator's
in-flight formation change or uploaded route does not change it.

Pure apart from the logging in :class:`ConfigWatch`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from supervisor.formation.spec import FormationSpec
    from supervisor.navigation.plan import Mission

log = logging.getLogger(__name__)

#: Bits of SHA-256 kept (the DBC's ``FormationHash``/``MissionHash``).
HASH_BITS = 24
#: The hash of "no formation" / "no mission".
NONE = 0

_MISSION_COSMETIC = ("name", "source", "notes")


def _hash24(doc: Any) -> int:
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    h = int(hashlib.sha256(text.encode("utf-8")).hexdigest()[:HASH_BITS // 4], 16)
    return h or 1  # 0 means "none"


def formation_hash(spec: FormationSpec | None) -> int:
    """24-bit identity of ``spec`` (``NONE`` without one)."""
    if spec is None:
        return NONE
    doc = spec.to_dict()
    doc.pop("description", None)
    return _hash24(doc)


def mission_hash(mission: Mission | None) -> int:
    """24-bit identity of ``mission`` (``NONE`` without one)."""
    if mission is None:
        return NONE
    doc = dataclasses.asdict(mission)
    for k in _MISSION_COSMETIC:
        doc.pop(k, None)
    return _hash24(doc)


@dataclass(frozen=True, slots=True)
class ConfigId:
    """The formation's and the mission's hashes."""

    formation: int
    mission: int

    @classmethod
    def of(cls, formation: FormationSpec | None, mission: Mission | None) -> ConfigId:
        """The identity of a supervisor started with ``formation`` and ``mission``."""
        return cls(formation_hash(formation), mission_hash(mission))

    def values(self) -> dict[str, float]:
        """The ``SUP_OwnConfig`` signal values."""
        return {"FormationHash": self.formation, "MissionHash": self.mission}

    @classmethod
    def from_values(cls, values: dict[str, float]) -> ConfigId:
        """From a ``RADIO_PeerConfig<kk>`` frame's signal values."""
        return cls(int(values["FormationHash"]), int(values["MissionHash"]))

    def differences(self, other: ConfigId) -> list[str]:
        """What differs from ``other``, in words (empty: the same)."""
        out = []
        if self.formation != other.formation:
            out.append(f"formation {other.formation:06x} (this aircraft {self.formation:06x})")
        if self.mission != other.mission:
            out.append(f"mission {other.mission:06x} (this aircraft {self.mission:06x})")
        return out

    def __str__(self) -> str:
        return f"formation {self.formation:06x}, mission {self.mission:06x}"


class ConfigWatch:
    """Which peers fly another configuration than this aircraft's.

    ``update`` takes the peers' last heard identities (those not heard at all are
    ``unknown``, never a mismatch) and logs one line per peer when its verdict changes, so a
    mismatch is said once, not every tick. ``counters["config_mismatch_seen"]`` counts
    the peers found mismatched (each time a peer turns so).
    """

    def __init__(self, own: ConfigId, aircraft_id: int) -> None:
        self.own = own
        self.aircraft_id = aircraft_id
        self._verdict: dict[int, bool] = {}
        self.counters: dict[str, int] = {"config_mismatch_seen": 0}

    def update(self, heard: dict[int, ConfigId]) -> set[int]:
        """The ids of the peers in ``heard`` whose identity differs from this aircraft's."""
        out: set[int] = set()
        for pid, cid in sorted(heard.items()):
            diff = self.own.differences(cid)
            if diff:
                out.add(pid)
            before = self._verdict.get(pid)
            if before == bool(diff):
                continue
            self._verdict[pid] = bool(diff)
            if diff:
                self.counters["config_mismatch_seen"] += 1
                log.warning("aircraft %d: peer %d flies another configuration: %s",
                            self.aircraft_id, pid, "; ".join(diff))
            elif before is not None:
                log.info("aircraft %d: peer %d flies this aircraft's configuration (%s)",
                         self.aircraft_id, pid, self.own)
        return out

    def verdict(self, peer_id: int) -> str:
        """``same``, ``different`` or ``unknown`` (nothing heard from it yet)."""
        v = self._verdict.get(peer_id)
        return "unknown" if v is None else ("different" if v else "same")
