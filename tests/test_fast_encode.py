"""The compiled encoders equal cantools' strict encode wherever they answer."""

from __future__ import annotations

import math
import random

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from supervisor.faults import fault_signals, fault_values
from supervisor.io.contract import Contract, compile_encoder, default_dbc_path

DB = cantools.database.load_file(str(default_dbc_path()))
MESSAGES = list(DB.messages)
NO_FAULTS = fault_values(fault_signals(Contract.load().by_name["SUP_Status"]), set())



def _value(sig: cantools.database.can.Signal, rng: random.Random) -> float:
    lo = sig.minimum if sig.minimum is not None else -1000.0
    hi = sig.maximum if sig.maximum is not None else 1000.0
    kind = rng.random()
    if kind < 0.1:
        return lo
    if kind < 0.2:
        return hi
    if kind < 0.3:
        return int(rng.uniform(lo, hi))
    return rng.uniform(lo, hi)


def _cantools(msg: cantools.database.can.Message, values: dict) -> bytes | None:
    try:
        return bytes(msg.encode(values, scaling=True, padding=False, strict=True))
    except Exception:
        return None


def test_every_contract_frame_has_a_fast_encoder() -> None:
    assert all(compile_encoder(m) is not None for m in MESSAGES)


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: m.name)
def test_fast_equals_cantools_on_random_values(msg: cantools.database.can.Message) -> None:
    enc = compile_encoder(msg)
    assert enc is not None
    rng = random.Random(msg.frame_id)
    for _ in range(300):
        values = {s.name: _value(s, rng) for s in msg.signals}
        got = enc(values)
        want = _cantools(msg, values)
        assert got is not None and got == want, (values, got, want)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(MESSAGES), st.data())
def test_fast_never_disagrees(msg: cantools.database.can.Message, data: st.DataObject) -> None:
    """Wherever the fast encoder answers, cantools gives the same bytes; where cantools
    refuses, the fast encoder does too (returns None and leaves the error to cantools)."""
    enc = compile_encoder(msg)
    assert enc is not None
    values: dict = {}
    for sig in msg.signals:
        values[sig.name] = data.draw(st.one_of(
            st.floats(allow_nan=True, allow_infinity=True),
            st.integers(min_value=-(1 << 40), max_value=1 << 40),
            st.floats(min_value=sig.minimum or -1e3, max_value=sig.maximum or 1e3)),
            label=sig.name)
    if data.draw(st.booleans(), label="drop one") and len(values) > 1:
        values.pop(next(iter(values)))
    if data.draw(st.booleans(), label="extra key"):
        values["NoSuchSignal"] = 1.0
    got = enc(values)
    want = _cantools(msg, values)
    if got is not None:
        assert got == want
    if want is None:
        assert got is None


def test_contract_encode_keeps_its_errors_and_e2e() -> None:
    fast, slow = Contract.load(), Contract.load(fast_decode=False)
    values = {"SupState": 2, "ActiveModule": 1, "FormationMode": 2, **NO_FAULTS,
              "LeaderId": 0, "AircraftId": 1, "Role": 2}
    for _ in range(20):  # alive counter and CRC advance the same way
        assert fast.encode("SUP_Status", values) == slow.encode("SUP_Status", values)
    for bad in ({**values, "SupState": math.nan}, {**values, "Role": 99},
                {k: v for k, v in values.items() if k != "Role"}):
        with pytest.raises(ValueError) as a:
            fast.encode("SUP_Status", bad)
        with pytest.raises(ValueError) as b:
            slow.encode("SUP_Status", bad)
        assert str(a.value) == str(b.value)
