"""The CAN contract: the project's DBC, loaded with cantools, plus the checks cantools leaves out.

cantools decodes and encodes; it does not reject over-long frames, does no range check on
decode, and raises ``KeyError`` for unknown ids. This module wraps it so that every received
frame either becomes a ``(name, values)`` pair that is safe to use, or a ``FrameError`` whose
``kind`` names the counter it is booked under. Frames that carry ``CRC`` and ``AliveCounter``
signals are end-to-end protected (see :mod:`supervisor.io.e2e`).

The receive path is the supervisor's hottest loop (every frame on the bus passes it), and
cantools' general decoder costs several microseconds a frame. So at load each frame also gets
a small decoder compiled from its cantools signal definitions (:func:`compile_decoder`) that
unpacks, scales and range-checks in one step. It only ever *accepts*: a frame it cannot vouch
for (any value out of range) goes through cantools and the full checks, which decide and
word the rejection. cantools stays the source of truth: the compiled decoder is derived from
its database objects and tested equal to ``Message.decode`` for every frame of the DBC.
"""

from __future__ import annotations

import math
import os
import re
import struct
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import CodeType
from typing import Any, cast

import cantools
from cantools.database.can import Database, Message, Signal
from cantools.database.conversion import BaseConversion, IdentityConversion, LinearConversion

from supervisor.errors import ContractError, FrameError, os_error_text
from supervisor.io import e2e

#: The kinds under which a rejected frame is counted.
BAD_FRAME_KINDS = (
    "error_frame", "remote_frame", "unknown_id", "bad_length", "crc", "counter",
    "out_of_range", "not_finite", "decode",
)

_PEER_NAME = re.compile(r"^RADIO_Peer(Position|Motion|Intent)(\d\d)$")

#: A protected frame's receiver forgets its sender's alive counter after this many of the
#: frame's DBC cycle times without a valid frame (event frames: E2E_MIN_TIMEOUT_S).
E2E_TIMEOUT_CYCLES = 5
E2E_MIN_TIMEOUT_S = 0.5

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


#: A compiled decoder: the frame's values, or None where cantools and the checks must decide.
FastDecoder = Callable[[bytes | bytearray], "dict[str, float] | None"]

_STRUCT_CODES = {8: "b", 16: "h", 32: "i", 64: "q"}


def _literal(value: float, consts: dict[str, Any]) -> str:
    """Source text for a constant: a literal where it round-trips exactly, else a name."""
    if type(value) is int or (type(value) is float and math.isfinite(value)):
        return repr(value)
    name = f"_c{len(consts)}"
    consts[name] = value
    return name


def _adding_zero_is_exact(scale: float, offset: float) -> bool:
    """Whether ``raw * scale + offset`` equals ``raw * scale`` for every integer raw value:
    offset 0 and a product that is never -0.0 (which + 0 would turn into 0.0)."""
    if offset != 0:
        return False
    if type(scale) is int:
        return True
    return scale >= sys.float_info.min  # positive, and no underflow to -0.0 for raw < 0


_CODE: dict[tuple[str, str], CodeType] = {}


def _compiled(src: str, filename: str) -> CodeType:
    """``compile(src, filename, "exec")``, once per process for each generated source: every
    IO manager loads the contract and builds the same codecs (the bench, a campaign, many)."""
    code = _CODE.get((src, filename))
    if code is None:
        code = _CODE[(src, filename)] = compile(src, filename, "exec")
    return code


def _raw_bounds(sig: Signal) -> tuple[int, int]:
    if sig.is_signed:
        return -(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1
    return 0, (1 << sig.length) - 1


def compile_decoder(message: Message,
                    ranges: Sequence[tuple[str, float, float]] = ()) -> FastDecoder | None:
    """A decoder for ``message`` equal to ``message.decode(data, decode_choices=False,
    scaling=True)`` on its length's data, that also applies the ``ranges`` check.

    The decoder is generated Python source built from cantools' signal definitions (start
    bit, length, byte order, signedness and cantools' own conversion of scale and offset),
    the way ``dataclasses`` builds ``__init__``: byte-aligned 8/16/32/64-bit fields come out
    of one ``struct`` unpack, the others are shifted and masked out of the payload read as
    one integer. It returns None when a value lies outside ``ranges``, leaving the rejection
    (and its message) to the full path. Returns None (no fast decoder: use cantools) for
    frames it does not handle: multiplexed, container, float signals, signals that do not
    fit the frame.
    """
    signals = list(message.signals)
    nbytes = int(message.length)
    nbits = 8 * nbytes
    if (message.is_multiplexed() or message.is_container or not signals
            or any(s.is_float or s.length < 1 for s in signals)):
        return None
    consts: dict[str, Any] = {"_from_bytes": int.from_bytes}
    lines: list[str] = []
    raw: dict[str, str] = {}
    # Byte-aligned whole-width fields, one struct per byte order, non-overlapping.
    for order, prefix in (("little_endian", "<"), ("big_endian", ">")):
        fields: list[tuple[int, Signal]] = []
        end = 0
        for sig in sorted(signals, key=lambda s: s.start):
            if sig.byte_order != order or sig.length not in _STRUCT_CODES:
                continue
            if order == "little_endian":
                if sig.start % 8:
                    continue
                offset = sig.start // 8
            else:
                if sig.start % 8 != 7:
                    continue
                offset = sig.start // 8
            if offset < end or offset + sig.length // 8 > nbytes:
                continue
            fields.append((offset, sig))
            end = offset + sig.length // 8
        if not fields:
            continue
        fmt, pos, names = prefix, 0, []
        for offset, sig in fields:
            fmt += "x" * (offset - pos)
            code = _STRUCT_CODES[sig.length]
            fmt += code if sig.is_signed else code.upper()
            pos = offset + sig.length // 8
            names.append(f"r{len(raw)}")
            raw[sig.name] = names[-1]
        fmt += "x" * (nbytes - pos)
        unpacker = f"_unpack_{order[0]}"
        consts[unpacker] = struct.Struct(fmt).unpack
        lines.append(f"    {', '.join(names)}, = {unpacker}(data)")
    # Everything else: shift and mask out of the payload as one integer.
    words: set[str] = set()
    for sig in signals:
        if sig.name in raw:
            continue
        if sig.byte_order == "little_endian":
            word, shift = "xl", sig.start
        else:
            msb = 8 * (sig.start // 8) + (7 - sig.start % 8)  # network bit number
            word, shift = "xb", nbits - msb - sig.length
        if shift < 0 or shift + sig.length > nbits:
            return None
        if word not in words:
            words.add(word)
            order = "little" if word == "xl" else "big"
            lines.append(f"    {word} = _from_bytes(data, {order!r})")
        name = f"r{len(raw)}"
        raw[sig.name] = name
        lines.append(f"    {name} = ({word} >> {shift}) & {(1 << sig.length) - 1:#x}")
        if sig.is_signed:
            lines.append(f"    {name} -= ({name} & {1 << (sig.length - 1):#x}) << 1")
    # Scale as cantools does (its conversion without choices), then check the ranges.
    bounds = {n: (lo, hi) for n, lo, hi in ranges}
    out: list[str] = []
    for k, sig in enumerate(signals):
        conv = BaseConversion.factory(scale=sig.conversion.scale, offset=sig.conversion.offset,
                                      choices=None, is_float=False)
        r = raw[sig.name]
        if isinstance(conv, IdentityConversion):
            v = r
        else:
            v = f"v{k}"
            expr = f"{r} * {_literal(conv.scale, consts)}"
            if not _adding_zero_is_exact(conv.scale, conv.offset):
                expr += f" + {_literal(conv.offset, consts)}"
            lines.append(f"    {v} = {expr}")
        out.append(f"{sig.name!r}: {v}")
        if sig.name in bounds:
            # The scaling is monotonic, so the raw extremes give the values' extremes: a
            # bound that no raw value can cross needs no check.
            lo, hi = bounds[sig.name]
            ends = [cast(float, conv.raw_to_scaled(x, False)) for x in _raw_bounds(sig)]
            low, high = min(ends) < lo, max(ends) > hi
            if not all(math.isfinite(e) for e in ends):  # a degenerate scale: check both
                low = high = True
            if low and high:
                test = f"{_literal(lo, consts)} <= {v} <= {_literal(hi, consts)}"
            elif low:
                test = f"{v} >= {_literal(lo, consts)}"
            elif high:
                test = f"{v} <= {_literal(hi, consts)}"
            if low or high:
                lines.append(f"    if not {test}:\n        return None")
    if set(bounds) - set(raw):
        return None
    src = "def decode(data):\n" + "\n".join(lines) + f"\n    return {{{', '.join(out)}}}\n"
    namespace: dict[str, Any] = dict(consts)
    exec(_compiled(src, f"<decoder {message.name}>"), namespace)
    fn: FastDecoder = namespace["decode"]
    fn.__doc__ = src  # the generated source, for whoever inspects a decoder
    return fn


FastEncoder = Callable[[Mapping[str, Any]], "bytes | None"]


def compile_encoder(message: Message) -> FastEncoder | None:
    """An encoder for ``message`` equal to ``message.encode(values, scaling=True,
    padding=False, strict=True)`` for the values it accepts, and None for the rest.

    It accepts exactly the signal names of the frame, each an ``int`` or ``float`` inside
    the signal's DBC minimum/maximum (cantools' own tolerance) whose raw value (cantools'
    own ``numeric_scaled_to_raw``) fits the signal's bits; anything else returns None, and
    the caller takes cantools' path, which encodes what cantools accepts (a raw value in a
    value table, say) and raises its own error for the rest. Little-endian integer signals
    only: a frame with big-endian, float or multiplexed signals gets no fast encoder.
    """
    signals = list(message.signals)
    if (message.is_multiplexed() or message.is_container or not signals
            or any(s.is_float or s.byte_order != "little_endian" or s.length < 1
                   for s in signals)):
        return None
    nbytes = int(message.length)
    if any(s.start + s.length > 8 * nbytes for s in signals):
        return None
    # Generated straight-line code (as compile_decoder's), one block per signal: the
    # checks in the order the signals come, cantools' LinearConversion.numeric_scaled_to_raw
    # written out (the same arithmetic on the same constants), any other conversion called.
    consts: dict[str, Any] = {"_names": frozenset(s.name for s in signals),
                              "_to_bytes": int.to_bytes}
    lines = [f"    if len(values) != {len(signals)} or values.keys() != _names:",
             "        return None", "    word = 0"]
    for k, sig in enumerate(signals):
        conv = sig.conversion
        tol = abs(conv.scale) * 1e-6
        lo = -math.inf if sig.minimum is None else sig.minimum - tol
        hi = math.inf if sig.maximum is None else sig.maximum + tol
        rlo, rhi = _raw_bounds(sig)
        consts[f"_lo{k}"], consts[f"_hi{k}"] = lo, hi
        lines += [f"    v = values[{sig.name!r}]",
                  "    if type(v) is not float and type(v) is not int:",
                  "        return None",
                  f"    if not _lo{k} <= v <= _hi{k}:",
                  "        return None"]
        if type(conv) is IdentityConversion and not conv.is_float:
            lines.append("    raw = round(v)")
        elif type(conv) is LinearConversion and not conv.is_float:
            consts[f"_off{k}"], consts[f"_scale{k}"] = conv.offset, conv.scale
            lines.append(f"    raw = round((v - _off{k}) / _scale{k})")
        else:
            consts[f"_to_raw{k}"] = conv.numeric_scaled_to_raw
            lines.append(f"    raw = _to_raw{k}(v)")
        lines += [f"    if type(raw) is not int or not {rlo!r} <= raw <= {rhi!r}:",
                  "        return None",
                  f"    word |= (raw & {(1 << sig.length) - 1:#x}) << {sig.start}"]
    lines.append(f"    return _to_bytes(word, {nbytes}, 'little')")
    src = "def encode(values):\n" + "\n".join(lines) + "\n"
    namespace: dict[str, Any] = dict(consts)
    exec(_compiled(src, f"<encoder {message.name}>"), namespace)
    fn: FastEncoder = namespace["encode"]
    fn.__doc__ = src  # the generated source, for whoever inspects an encoder
    return fn


def e2e_timeout_s(message: Message) -> float:
    """How long a receiver of ``message`` waits before it takes a new alive-counter stream:
    ``E2E_TIMEOUT_CYCLES`` of its DBC cycle time, at least ``E2E_MIN_TIMEOUT_S``."""
    cycle = (message.cycle_time or 0) / 1000.0
    return max(E2E_TIMEOUT_CYCLES * cycle, E2E_MIN_TIMEOUT_S)


@dataclass(slots=True)
class FrameSpec:
    """What the receive path needs to know about one frame, precomputed once.

    ``fast`` is the frame's compiled decoder (None: cantools decodes it). ``name`` and
    ``length`` repeat what ``message`` says, kept flat for the hot path.
    """

    message: Message
    protected: bool
    ranges: tuple[tuple[str, float, float], ...]
    has_float: bool
    peer_id: int | None = None
    receiver: e2e.E2EReceiver | None = None
    fast: FastDecoder | None = None
    fast_encode: FastEncoder | None = None
    name: str = field(init=False)
    length: int = field(init=False)

    def __post_init__(self) -> None:
        self.name = self.message.name
        self.length = int(self.message.length)


@dataclass(slots=True)
class _TxState:
    counter: int = 0


#: DBC files parsed in this process, by path, modification time and size: ``supervisor run``
#: checks the config (the DBC included) and then builds its contract from the same file, and
#: a parse costs a quarter of a second here, seconds on a slow board. The database is only
#: read after loading; each Contract keeps its own receiver state.
_parsed: dict[tuple[str, int, int], Any] = {}


def _parse_dbc(p: Path) -> Any:
    st = p.stat()
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    db = _parsed.get(key)
    if db is None:
        db = cantools.database.load_file(str(p), strict=True)
        if len(_parsed) >= 8:
            _parsed.pop(next(iter(_parsed)))
        _parsed[key] = db
    return db


@dataclass
class Contract:
    """The loaded DBC with receive checks and protected encoding.

    ``max_counter_delta`` is the largest alive-counter jump accepted on protected frames.
    A ``Contract`` holds per-id receive and transmit counter state, so use one per bus.
    ``fast_decode=False`` decodes every frame with cantools (for tests and comparison).
    """

    db: Database
    path: Path
    max_counter_delta: int = 3
    fast_decode: bool = True
    specs: dict[int, FrameSpec] = field(init=False)
    by_name: dict[str, Message] = field(init=False)
    _tx: dict[int, _TxState] = field(init=False, default_factory=dict)
    #: name -> (CAN id, spec), for the send path
    _named: dict[str, tuple[int, FrameSpec]] = field(init=False, default_factory=dict,
                                                     repr=False, compare=False)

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
                receiver=e2e.E2EReceiver(m.frame_id, self.max_counter_delta,
                                         timeout_s=e2e_timeout_s(m)) if protected else None,
                fast=compile_decoder(m, ranges) if self.fast_decode else None,
                fast_encode=compile_encoder(m) if self.fast_decode else None,
            )
            self.by_name[m.name] = m
            self._named[m.name] = (int(m.frame_id), self.specs[m.frame_id])
        missing = [n for n in REQUIRED_FRAMES if n not in self.by_name]
        if missing:
            raise ContractError(f"{self.path}: DBC lacks required frames: {', '.join(missing)}")

    @classmethod
    def load(cls, path: str | Path | None = None, *, max_counter_delta: int = 3,
             fast_decode: bool = True) -> Contract:
        """Load the DBC at ``path`` (default: the shipped one)."""
        p = Path(path) if path is not None else default_dbc_path()
        try:
            db = _parse_dbc(p)
        except FileNotFoundError as exc:
            raise ContractError(f"{p}: DBC file not found") from exc
        except OSError as exc:
            raise ContractError(f"{p}: cannot read DBC: {os_error_text(exc)}") from exc
        except Exception as exc:  # cantools raises many parser-specific types
            raise ContractError(f"{p}: cannot load DBC: {exc}") from exc
        if not isinstance(db, Database):
            raise ContractError(f"{p}: not a CAN database")
        return cls(db, p, max_counter_delta, fast_decode)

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
               now: float | None = None) -> tuple[FrameSpec, dict[str, float]]:
        """Decode and check one received frame, or raise ``FrameError``. ``now`` (the
        receive time, s) lets a protected frame's receiver resynchronise on a sender that
        was silent longer than its timeout (``e2e_timeout_s``)."""
        if is_error_frame or is_remote_frame or is_extended_id:
            if is_error_frame:
                raise FrameError("error_frame", arbitration_id, "CAN error frame")
            if is_remote_frame:
                raise FrameError("remote_frame", arbitration_id, "remote frames are not used")
            raise FrameError("unknown_id", arbitration_id, "id not in the contract")
        spec = self.specs.get(arbitration_id)
        if spec is None:
            raise FrameError("unknown_id", arbitration_id, "id not in the contract")
        if len(data) != spec.length:
            raise FrameError("bad_length", arbitration_id,
                             f"{spec.name} has {len(data)} bytes, expected {spec.length}")
        receiver = spec.receiver
        if receiver is not None:
            result = receiver.check(data, now)
            if result is not e2e.Check.OK:
                self._e2e_verdict(spec, arbitration_id, result)
        fast = spec.fast
        if fast is not None:
            values = fast(data)
            if values is not None:
                return spec, values
        return spec, self._decode_checked(spec, arbitration_id, data)

    @staticmethod
    def _e2e_verdict(spec: FrameSpec, arbitration_id: int, result: e2e.Check) -> None:
        """Raise for an E2E check result that rejects the frame (the others accept it)."""
        if result is e2e.Check.CRC:
            raise FrameError("crc", arbitration_id, f"{spec.name}: CRC mismatch")
        if result in (e2e.Check.REPEATED, e2e.Check.WRONG_SEQUENCE, e2e.Check.BAD_COUNTER):
            raise FrameError("counter", arbitration_id, f"{spec.name}: alive counter "
                             f"{result.value.replace('_', ' ')}")

    @staticmethod
    def _decode_checked(spec: FrameSpec, arbitration_id: int,
                        data: bytes | bytearray) -> dict[str, float]:
        """cantools decode, then the finite and range checks (the reference path)."""
        m = spec.message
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
        return values

    def encode(self, name: str, values: dict[str, float]) -> tuple[int, bytes]:
        """Encode ``values`` for frame ``name``; protected frames get counter and CRC.

        Values are checked strictly (cantools raises for out-of-range values); the caller's
        job is to clamp to the contract's ranges first.
        """
        named = self._named.get(name)
        if named is None:
            raise ContractError(f"{self.path}: no frame named {name!r}")
        frame_id, spec = named
        m = spec.message
        if spec.protected:
            values = {**values, "CRC": 0, "AliveCounter": 0}
        fast = spec.fast_encode(values) if spec.fast_encode is not None else None
        if fast is not None:
            data = bytearray(fast)
        else:
            try:
                data = bytearray(m.encode(values, scaling=True, padding=False, strict=True))
            except Exception as exc:
                raise ContractError(f"cannot encode {name}: {exc}") from exc
        if spec.protected:
            tx = self._tx.setdefault(frame_id, _TxState())
            e2e.protect(frame_id, data, tx.counter)
            tx.counter = (tx.counter + 1) % e2e.COUNTER_MODULO
        return frame_id, bytes(data)

    def reset_receivers(self) -> None:
        """Forget all alive-counter state (after the bus was reopened)."""
        for spec in self.specs.values():
            if spec.receiver is not None:
                spec.receiver.reset()

    def reset_transmitters(self) -> None:
        """Start every protected frame's alive counter at 0 again, as a restarted sender
        does (the bench's revived supervisor)."""
        self._tx.clear()

    def clamp(self, name: str, values: dict[str, float]) -> dict[str, float]:
        """``values`` clamped into the DBC ranges of frame ``name``, for a sender whose
        physical values may stray past what the frame can carry (a state, not a command)."""
        named = self._named.get(name)
        if named is None:
            raise ContractError(f"{self.path}: no frame named {name!r}")
        spec = named[1]
        out = dict(values)
        for sig, lo, hi in spec.ranges:
            if sig in out:
                out[sig] = min(max(out[sig], lo), hi)
        return out
