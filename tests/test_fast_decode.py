"""The compiled frame decoders equal cantools: same values (and types, and key order) for
every frame of the contract on any payload, the same verdict (value or rejection kind and
message) through ``Contract.decode``, and the same for layouts the shipped DBC does not use
(big-endian, signed odd widths, negative scales, offsets, integer conversions)."""

from __future__ import annotations

import random
from collections import OrderedDict
from typing import Any, Literal

import pytest
from cantools.database.can import Message, Signal
from cantools.database.conversion import BaseConversion
from hypothesis import given, settings
from hypothesis import strategies as st

from supervisor.errors import FrameError
from supervisor.io import e2e
from supervisor.io.contract import Contract, compile_decoder

CONTRACT = Contract.load()
SPECS = sorted(CONTRACT.specs.values(), key=lambda s: s.message.frame_id)


def reference(message: Message, data: bytes) -> dict[str, Any]:
    return message.decode(data, decode_choices=False, scaling=True)  # type: ignore[return-value]


def in_ranges(values: dict[str, Any], ranges: tuple[tuple[str, float, float], ...]) -> bool:
    return all(not (values[n] < lo or values[n] > hi) for n, lo, hi in ranges)


def assert_same(message: Message, ranges: Any, data: bytes) -> bool:
    """The compiled decoder's result on ``data`` against cantools; True if it accepted."""
    fast = compile_decoder(message, ranges)
    assert fast is not None, message.name
    ref = reference(message, data)
    got = fast(data)
    if got is None:
        assert not in_ranges(ref, ranges), (message.name, data.hex(), ref)
        return False
    assert list(got.items()) == list(ref.items()), (message.name, data.hex())
    assert [type(v) for v in got.values()] == [type(v) for v in ref.values()]
    assert in_ranges(ref, ranges)
    return True


def test_every_contract_frame_has_a_compiled_decoder() -> None:
    assert all(spec.fast is not None for spec in SPECS)


@pytest.mark.parametrize("spec", SPECS, ids=[s.name for s in SPECS])
def test_compiled_decoder_equals_cantools_on_random_and_edge_payloads(spec: Any) -> None:
    rng = random.Random(spec.message.frame_id)
    payloads = [bytes(8), b"\xff" * 8]
    for sig in spec.message.signals:  # each signal alone at its raw extremes, rest 0 or ones
        if sig.is_signed:
            extremes = [-(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1, -1]
        else:
            extremes = [(1 << sig.length) - 1, 1 << (sig.length - 1)]
        for raw in extremes:
            only = spec.message.encode({s.name: raw if s is sig else 0
                                        for s in spec.message.signals},
                                       scaling=False, strict=False)
            payloads += [bytes(only), bytes(b ^ 0xFF for b in only)]
    payloads += [bytes(rng.getrandbits(8) for _ in range(8)) for _ in range(400)]
    accepted = sum(assert_same(spec.message, spec.ranges, p) for p in payloads)
    # In-range frames made by the encoder are accepted, not left to the slow path.
    for _ in range(50):
        values = {}
        for s in spec.message.signals:
            lo, hi = float(s.minimum), float(s.maximum)
            values[s.name] = s.conversion.raw_to_scaled(
                round((rng.uniform(lo, hi) - s.offset) / s.scale), False)
            values[s.name] = min(max(values[s.name], lo), hi)
        data = spec.message.encode(values, scaling=True, strict=False)
        if in_ranges(reference(spec.message, data), spec.ranges):
            assert assert_same(spec.message, spec.ranges, data)
            accepted += 1
    assert accepted > 0


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(SPECS), st.binary(min_size=8, max_size=8))
def test_compiled_decoder_equals_cantools_hypothesis(spec: Any, data: bytes) -> None:
    assert_same(spec.message, spec.ranges, data)


def verdict(c: Contract, fid: int, data: bytes, **kw: bool) -> tuple[str, Any]:
    try:
        _, values = c.decode(fid, data, **kw)
    except FrameError as exc:
        return "rejected", (exc.kind, str(exc))
    return "accepted", list(values.items())


def test_contract_decode_same_verdicts_with_and_without_compiled_decoders() -> None:
    """Good, corrupt, short, unknown, repeated and out-of-range frames: the fast contract
    accepts and rejects exactly what the cantools-only one does, with the same messages."""
    fast, slow = Contract.load(), Contract.load(fast_decode=False)
    tx = Contract.load(fast_decode=False)
    assert all(s.fast is None for s in slow.specs.values())
    rng = random.Random(7)
    kinds: dict[str, int] = {}
    ids = [*fast.frame_ids, 0x7FF, 0x3AB]
    for i in range(4000):
        fid = rng.choice(ids)
        kw = {"is_error_frame": i % 97 == 0, "is_remote_frame": i % 89 == 0,
              "is_extended_id": i % 83 == 0}
        data = bytes(rng.getrandbits(8) for _ in range(8))
        spec = fast.specs.get(fid)
        if spec is not None and spec.protected and rng.random() < 0.7:
            p = bytearray(data)  # a valid CRC, random counter: ok, repeated or jumped
            e2e.protect(fid, p, rng.randrange(15))
            data = bytes(p)
        if rng.random() < 0.05:
            data = data[:rng.randrange(8)]
        if spec is not None and not spec.protected and rng.random() < 0.3:
            name = spec.name  # a valid frame from the encoder
            values = {s.name: float(s.minimum or 0) for s in spec.message.signals}
            data = tx.encode(name, values)[1]
        a, b = verdict(fast, fid, data, **kw), verdict(slow, fid, data, **kw)
        assert a == b, (hex(fid), data.hex(), kw)
        key = a[1][0] if a[0] == "rejected" else "accepted"
        kinds[key] = kinds.get(key, 0) + 1
    # the comparison covered every verdict it can produce here
    assert {"accepted", "error_frame", "remote_frame", "unknown_id", "bad_length", "crc",
            "counter", "out_of_range"} <= set(kinds), kinds


# -- layouts beyond the shipped DBC ---------------------------------------------------------

ByteOrder = Literal["little_endian", "big_endian"]
SCALES = [1, 2, 0.1, 0.01, 1e-7, 0.2, -0.5, 0.25, 3.0]
OFFSETS = [0, -500, 0.5, 1000, -1, 2.0]


def _bits(start: int, length: int, order: ByteOrder) -> set[int]:
    """Physical bits (8 * byte + bit) of a signal, in cantools' numbering."""
    if order == "little_endian":
        return {8 * ((start + i) // 8) + (start + i) % 8 for i in range(length)}
    n0 = 8 * (start // 8) + 7 - start % 8
    return {8 * ((n0 + i) // 8) + 7 - (n0 + i) % 8 for i in range(length)}


@st.composite
def messages(draw: st.DrawFn) -> tuple[Message, tuple[tuple[str, float, float], ...]]:
    nbytes = draw(st.sampled_from([1, 2, 4, 6, 8]))
    used: set[int] = set()
    signals = []
    ranges = []
    for k in range(draw(st.integers(1, 8))):
        order: ByteOrder = draw(st.sampled_from(["little_endian", "big_endian"]))
        length = draw(st.sampled_from([1, 3, 4, 7, 8, 9, 12, 16, 24, 32, 33, 64]))
        if length > 8 * nbytes:
            continue
        aligned = draw(st.booleans())
        start = draw(st.integers(0, 8 * nbytes - 1))  # cantools' start bit (MSB if big)
        if aligned:  # on a byte boundary, where the struct path may take it
            start = start - start % 8 + (0 if order == "little_endian" else 7)
        bits = _bits(start, length, order)
        if bits & used or max(bits) >= 8 * nbytes:
            continue
        used |= bits
        signed = draw(st.booleans()) and length > 1
        scale, offset = draw(st.sampled_from(SCALES)), draw(st.sampled_from(OFFSETS))
        choices: Any = OrderedDict({0: "zero", 1: "one"}) if draw(st.booleans()) else None
        conv = BaseConversion.factory(scale=scale, offset=offset, choices=choices)
        name = f"S{k}"
        signals.append(Signal(name, start, length, order, signed, conversion=conv))
        if draw(st.booleans()):
            a = draw(st.floats(-1e6, 1e6, allow_nan=False))
            b = draw(st.floats(-1e6, 1e6, allow_nan=False))
            ranges.append((name, min(a, b), max(a, b)))
    if not signals:
        signals.append(Signal("S", 0, 8, "little_endian", False))
    return Message(0x123, "Synthetic", nbytes, signals, strict=True), tuple(ranges)


@settings(max_examples=300, deadline=None)
@given(messages(), st.data())
def test_compiled_decoder_equals_cantools_on_synthetic_layouts(
        msg: tuple[Message, tuple[tuple[str, float, float], ...]], data: st.DataObject) -> None:
    message, ranges = msg
    for _ in range(5):
        payload = data.draw(st.binary(min_size=message.length, max_size=message.length))
        assert_same(message, ranges, payload)
    assert_same(message, (), bytes(message.length))
    assert_same(message, (), b"\xff" * message.length)


def test_frames_it_cannot_handle_fall_back_to_cantools() -> None:
    flt = Message(0x10, "Float", 8, [Signal("F", 0, 32, "little_endian", False,
                                            conversion=BaseConversion.factory(is_float=True))])
    assert compile_decoder(flt) is None
    mux = Message(0x11, "Mux", 8, [
        Signal("Sel", 0, 8, "little_endian", False, is_multiplexer=True),
        Signal("A", 8, 8, "little_endian", False, multiplexer_ids=[0], multiplexer_signal="Sel"),
        Signal("B", 8, 16, "little_endian", False, multiplexer_ids=[1],
               multiplexer_signal="Sel"),
    ])
    assert compile_decoder(mux) is None


@pytest.mark.parametrize("order", ["little_endian", "big_endian"])
def test_every_start_bit_and_width_of_one_signal(order: ByteOrder) -> None:
    """Exhaustive over positions: each width at each start bit that fits an 8-byte frame,
    signed and unsigned, with a byte-wide neighbour where there is room."""
    rng = random.Random(order)
    checked = 0
    for length in (1, 5, 8, 9, 16, 17, 32, 64):
        for start in range(64):
            bits = _bits(start, length, order)
            if max(bits) >= 64 or min(bits) < 0:
                continue
            for signed in (False, True):
                signals = [Signal("A", start, length, order, signed,
                                  conversion=BaseConversion.factory(scale=0.5, offset=-3))]
                free = [b for b in range(8) if not _bits(8 * b, 8, "little_endian") & bits]
                if free:
                    signals.append(Signal("B", 8 * free[0], 8, "little_endian", False))
                message = Message(0x1, "One", 8, signals, strict=True)
                for _ in range(4):
                    assert_same(message, (), bytes(rng.getrandbits(8) for _ in range(8)))
                checked += 1
    assert checked > 300
