"""The CAN contract: the project's DBC, loaded with cantools, plus the checks cantools leaves out.

cantools decodes and encodes; it does not reject over-long frames, does no range check on
decode, and raises ``KeyError`` for unknown ids. This module wraps it so that every received
frame either becomes a ``(name, values)`` pair that is safe to use, or a ``FrameError`` whose
``kind`` names the counter it is booked under. Frames that carry ``CRC`` and ``AliveCounter``
signals are end-to-end protected (see :mod:`supervisor.io.e2e`).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Database, Message

from supervisor.errors import ContractError, FrameError
from supervisor.io import e2e

#: The kinds under which a rejected frame is counted.
BAD_FRAME_KINDS = (
    "error_frame", "remote_frame", "unknown_id", "bad_length", "crc", "counter",
    "out_of_range", "not_finite", "decode",
)

_PEER_NAME = re.compile(r"^RADIO_Peer(Position|Motion)(\d\d)$")

#: Frames the supervisor must find in any DBC it is given.
REQUIRED_FRAMES = (
    "AP_Position", "AP_Kinematics", "AP_Attitude", "AP_Status", "SUP_Command", "SUP_Status",
    "SUP_Counters", "SUP_OwnPosition", "SUP_OwnMotion", "GND_OperatorCommand",
)


def default_dbc_path() -> Path:
    """The DBC shipped with the package (a copy of ``can_dbc/uav_formation.dbc``)."""
    env = os.environ.get("SUPERVISOR_DBC")
    if env:
        return Path(env)
    return Path(str(resources.files("supervisor") / "data" / "uav_formation.dbc"))


@dataclass(slots=True)
class FrameSpec:
    """What the receive path needs to know about one frame, precomputed once."""

    message: Message
    protected: bool
    ranges: tuple[tuple[str, float, float], ...]
    has_float: bool
    peer_id: int | None = None
    receiver: e2e.E2EReceiver | None = None


@dataclass(slots=True)
class _TxState:
    counter: int = 0


@dataclass
class Contract:
    """The loaded DBC with receive checks and protected encoding.

    ``max_counter_delta`` is the largest alive-counter jump accepted on protected frames.
    A ``Contract`` holds per-id receive and transmit counter state, so use one per bus.
    """

    db: Database
    path: Path
    max_counter_delta: int = 3
    specs: dict[int, FrameSpec] = field(init=False)
    by_name: dict[str, Message] = field(init=False)
    _tx: dict[int, _TxState] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.specs = {}
        self.by_name = {}
        for m in self.db.messages:
            names = {s.name for s in m.signals}
            protected = {"CRC", "AliveCounter"} <= names
            ranges = tuple(
                (s.name, float(s.minimum), float(s.maximum))
                for s in m.signals
                if s.minimum is not None and s.maximum is not None
                and s.name not in ("CRC", "AliveCounter")
            )
            match = _PEER_NAME.match(m.name)
            self.specs[m.frame_id] = FrameSpec(
                message=m,
                protected=protected,
                ranges=ranges,
                has_float=any(s.is_float for s in m.signals),
                peer_id=int(match.group(2)) if match else None,
                receiver=e2e.E2EReceiver(m.frame_id, self.max_counter_delta) if protected else None,
            )
            self.by_name[m.name] = m
        missing = [n for n in REQUIRED_FRAMES if n not in self.by_name]
        if missing:
            raise ContractError(f"{self.path}: DBC lacks required frames: {', '.join(missing)}")

    @classmethod
    def load(cls, path: str | Path | None = None, *, max_counter_delta: int = 3) -> Contract:
        """Load the DBC at ``path`` (default: the shipped one)."""
        p = Path(path) if path is not None else default_dbc_path()
        try:
            db = cantools.database.load_file(str(p), strict=True)
        except FileNotFoundError as exc:
            raise ContractError(f"{p}: DBC file not found") from exc
        except Exception as exc:  # cantools raises many parser-specific types
            raise ContractError(f"{p}: cannot load DBC: {exc}") from exc
        if not isinstance(db, Database):
            raise ContractError(f"{p}: not a CAN database")
        return cls(db, p, max_counter_delta)

    @property
    def frame_ids(self) -> list[int]:
        """Every CAN id of the contract (for kernel receive filters)."""
        return sorted(self.specs)

    def frame_id(self, name: str) -> int:
        """The CAN id of the frame called ``name``."""
        try:
            return int(self.by_name[name].frame_id)
        except KeyError as exc:
            raise ContractError(f"{self.path}: no frame named {name!r}") from exc

    def peer_frame_names(self, peer_id: int) -> tuple[str, str]:
        """Names of the position and motion frames of peer ``peer_id``."""
        return f"RADIO_PeerPosition{peer_id:02d}", f"RADIO_PeerMotion{peer_id:02d}"

    def decode(self, arbitration_id: int, data: bytes | bytearray, *, is_error_frame: bool = False,
               is_remote_frame: bool = False, is_extended_id: bool = False,
               ) -> tuple[FrameSpec, dict[str, float]]:
        """Decode and check one received frame, or raise ``FrameError``."""
        if is_error_frame:
            raise FrameError("error_frame", arbitration_id, "CAN error frame")
        if is_remote_frame:
            raise FrameError("remote_frame", arbitration_id, "remote frames are not used")
        spec = None if is_extended_id else self.specs.get(arbitration_id)
        if spec is None:
            raise FrameError("unknown_id", arbitration_id, "id not in the contract")
        m = spec.message
        if len(data) != m.length:
            raise FrameError("bad_length", arbitration_id,
                             f"{m.name} has {len(data)} bytes, expected {m.length}")
        if spec.receiver is not None:
            result = spec.receiver.check(data)
            if result is e2e.Check.CRC:
                raise FrameError("crc", arbitration_id, f"{m.name}: CRC mismatch")
            if result in (e2e.Check.REPEATED, e2e.Check.WRONG_SEQUENCE, e2e.Check.BAD_COUNTER):
                raise FrameError("counter", arbitration_id, f"{m.name}: alive counter "
                                 f"{result.value.replace('_', ' ')}")
        try:
            values: dict[str, Any] = m.decode(  # type: ignore[assignment]
                bytes(data), decode_choices=False, scaling=True
            )
        except Exception as exc:
            raise FrameError("decode", arbitration_id, f"{m.name}: {exc}") from exc
        if spec.has_float:
            for k, v in values.items():
                if not math.isfinite(v):
                    raise FrameError("not_finite", arbitration_id, f"{m.name}.{k} is {v}")
        for name, lo, hi in spec.ranges:
            v = values[name]
            if v < lo or v > hi:
                raise FrameError("out_of_range", arbitration_id,
                                 f"{m.name}.{name}={v:g} outside [{lo:g}, {hi:g}]")
        return spec, values

    def encode(self, name: str, values: dict[str, float]) -> tuple[int, bytes]:
        """Encode ``values`` for frame ``name``; protected frames get counter and CRC.

        Values are checked strictly (cantools raises for out-of-range values); the caller's
        job is to clamp to the contract's ranges first.
        """
        m = self.by_name.get(name)
        if m is None:
            raise ContractError(f"{self.path}: no frame named {name!r}")
        spec = self.specs[m.frame_id]
        if spec.protected:
            values = {**values, "CRC": 0, "AliveCounter": 0}
        try:
            data = bytearray(m.encode(values, scaling=True, padding=False, strict=True))
        except Exception as exc:
            raise ContractError(f"cannot encode {name}: {exc}") from exc
        if spec.protected:
            tx = self._tx.setdefault(m.frame_id, _TxState())
            e2e.protect(m.frame_id, data, tx.counter)
            tx.counter = (tx.counter + 1) % e2e.COUNTER_MODULO
        return int(m.frame_id), bytes(data)

    def reset_receivers(self) -> None:
        """Forget all alive-counter state (after the bus was reopened)."""
        for spec in self.specs.values():
            if spec.receiver is not None:
                spec.receiver.reset()

    def clamp(self, name: str, values: dict[str, float]) -> dict[str, float]:
        """``values`` clamped into the DBC ranges of frame ``name``, for a sender whose
        physical values may stray past what the frame can carry (a state, not a command)."""
        spec = self.specs[self.frame_id(name)]
        out = dict(values)
        for sig, lo, hi in spec.ranges:
            if sig in out:
                out[sig] = min(max(out[sig], lo), hi)
        return out
