"""The CAN contract: the DBC is complete, matches its generator, fits the bus, and its
end-to-end protection rejects what it must."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from supervisor.errors import ContractError, FrameError
from supervisor.io import e2e
from supervisor.io.contract import REQUIRED_FRAMES, Contract

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "can_dbc" / "uav_formation.dbc"
BITRATE = 500_000
AIRCRAFT = 16


def frame_bits_worst_case(dlc: int) -> int:
    """Classic CAN data frame, 11-bit id, with worst-case bit stuffing (Davis et al. 2007)."""
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


def test_committed_dbc_equals_generator_output() -> None:
    out = subprocess.run([sys.executable, str(ROOT / "can_dbc/tools/generate.py")],
                         capture_output=True, text=True, check=True).stdout
    assert out == DBC.read_text(), "regenerate: python can_dbc/tools/generate.py > can_dbc/..."


def test_every_required_frame_is_defined_with_units_rates_and_senders() -> None:
    c = Contract.load(DBC)
    for name in REQUIRED_FRAMES:
        m = c.by_name[name]
        assert m.length == 8 and not m.is_extended_frame
        assert m.senders, name
        if name != "GND_OperatorCommand":
            assert m.cycle_time, f"{name} has no cycle time"
    for k in range(16):
        for name in c.peer_frame_names(k):
            assert c.specs[c.frame_id(name)].peer_id == k
    assert c.by_name["AP_Position"].get_signal_by_name("Latitude").scale == 1e-7
    assert c.by_name["AP_Kinematics"].get_signal_by_name("GroundSpeed").unit == "m/s"
    assert all(fid <= 0x7FF for fid in c.frame_ids)
    for name in ("SUP_Command", "SUP_Status", "SUP_Counters", "GND_OperatorCommand"):
        assert c.specs[c.frame_id(name)].protected, name


def test_cantools_dump_lists_every_frame() -> None:
    exe = Path(sys.executable).with_name("cantools")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "cantools"]
    out = subprocess.run([*cmd, "dump", str(DBC)], capture_output=True, text=True,
                         check=True).stdout
    for name in Contract.load(DBC).by_name:
        assert f"Name:           {name}" in out


def test_bus_load_for_16_aircraft_is_under_40_percent() -> None:
    """One aircraft's bus: its telemetry, commands, status, own state, and 15 peers."""
    c = Contract.load(DBC)
    bits_per_s = 0.0
    for m in c.db.messages:
        spec = c.specs[m.frame_id]
        if spec.peer_id is not None and spec.peer_id >= AIRCRAFT - 1:
            continue  # peers 0..14 besides ourselves
        rate = 1000.0 / m.cycle_time if m.cycle_time else 3.0  # operator: 3 repeats/s
        bits_per_s += rate * frame_bits_worst_case(m.length)
    load = bits_per_s / BITRATE
    print(f"bus load, {AIRCRAFT} aircraft at {BITRATE} bit/s: {100 * load:.1f} %")
    assert load < 0.40


def _crc8_bitwise(data: bytes) -> int:
    """CRC-8 SAE J1850 the slow way: polynomial 0x1D, initial 0xFF, final XOR 0xFF."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def test_crc8_check_value() -> None:
    assert _crc8_bitwise(b"123456789") == 0x4B  # the reference meets the standard's check
    assert e2e.crc8_j1850(b"123456789") == 0x4B


def test_protected_frames_round_trip_and_reject_corruption_and_repeats() -> None:
    tx, rx = Contract.load(DBC), Contract.load(DBC)
    values = {"InControl": 1, "HoldHeading": 1, "HoldAltitude": 0, "HoldSpeed": 1,
              "TargetHeading": 271.5, "TargetAltitude": 120.4, "TargetSpeed": 21.3}
    fid, data = tx.encode("SUP_Command", values)
    _, got = rx.decode(fid, data)
    assert got["TargetHeading"] == pytest.approx(271.5)
    assert got["TargetAltitude"] == pytest.approx(120.4, abs=0.1)
    with pytest.raises(FrameError) as exc:
        rx.decode(fid, data)  # same counter again: a repeated (stale) frame
    assert exc.value.kind == "counter"
    fid, data = tx.encode("SUP_Command", values)
    bad = bytearray(data)
    bad[5] ^= 0x10
    with pytest.raises(FrameError) as exc:
        rx.decode(fid, bytes(bad))
    assert exc.value.kind == "crc"
    # The same payload under another protected id fails its CRC (data id is covered).
    with pytest.raises(FrameError) as exc:
        rx.decode(rx.frame_id("SUP_Status"), data)
    assert exc.value.kind == "crc"


def test_counter_jumps_lost_frames_and_wrong_sequence() -> None:
    r = e2e.E2EReceiver(0x80, max_delta=3)

    def frame(counter: int) -> bytes:
        p = bytearray(8)
        e2e.protect(0x80, p, counter)
        return bytes(p)

    assert r.check(frame(0)) is e2e.Check.INITIAL
    assert r.check(frame(1)) is e2e.Check.OK
    assert r.check(frame(4)) is e2e.Check.OK_SOME_LOST
    assert r.check(frame(12)) is e2e.Check.WRONG_SEQUENCE
    assert r.check(frame(13)) is e2e.Check.OK  # resynchronised
    assert r.check(frame(14)) is e2e.Check.OK
    assert r.check(frame(0)) is e2e.Check.OK  # wraps modulo 15
    stuck = bytearray(8)
    stuck[1] = 0x0F
    stuck[0] = e2e.frame_crc(0x80, stuck)
    assert r.check(bytes(stuck)) is e2e.Check.BAD_COUNTER


@given(st.integers(0, 0x7FF), st.binary(min_size=8, max_size=8), st.integers(0, 14))
def test_protect_then_check_accepts(data_id: int, payload: bytes, counter: int) -> None:
    p = bytearray(payload)
    e2e.protect(data_id, p, counter)
    assert e2e.E2EReceiver(data_id).check(p) is e2e.Check.INITIAL


def test_encode_refuses_out_of_range_values() -> None:
    with pytest.raises(ContractError, match="SUP_Command"):
        Contract.load(DBC).encode("SUP_Command", {"InControl": 1, "HoldHeading": 1,
                                                  "HoldAltitude": 1, "HoldSpeed": 1,
                                                  "TargetHeading": 400.0,
                                                  "TargetAltitude": 100.0, "TargetSpeed": 20.0})


def test_missing_or_broken_dbc_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ContractError, match="not found"):
        Contract.load(tmp_path / "nope.dbc")
    broken = tmp_path / "broken.dbc"
    broken.write_text("BO_ 12 Foo: 8 X\n SG_ garbage\n")
    with pytest.raises(ContractError, match=r"broken\.dbc"):
        Contract.load(broken)
    partial = tmp_path / "partial.dbc"
    partial.write_text(DBC.read_text().replace("SUP_Command", "SUP_Kommand"))
    with pytest.raises(ContractError, match="lacks required frames: SUP_Command"):
        Contract.load(partial)


def test_packaged_dbc_is_the_contract() -> None:
    spec = importlib.util.find_spec("supervisor")
    assert spec is not None and spec.origin is not None
    packaged = Path(spec.origin).parent / "data" / "uav_formation.dbc"
    assert packaged.read_text() == DBC.read_text()


@given(st.integers(0, 0x7FF), st.binary(min_size=1, max_size=12))
def test_frame_crc_is_crc8_over_data_id_and_payload_after_byte_0(data_id: int,
                                                                 payload: bytes) -> None:
    """The unrolled 8-byte path and the general loop both equal CRC-8 SAE J1850, computed
    bit by bit here (the reference is not the table-driven code under test)."""
    expected = _crc8_bitwise(bytes([data_id & 0xFF, data_id >> 8]) + payload[1:])
    assert e2e.frame_crc(data_id, payload) == expected
    if len(payload) >= 2:
        r = e2e.E2EReceiver(data_id)
        forged = bytes([expected]) + payload[1:]
        assert r.check(forged) is not e2e.Check.CRC
        assert e2e.E2EReceiver(data_id).check(bytes([expected ^ 1]) + payload[1:]) \
            is e2e.Check.CRC


def test_status_codes_are_the_dbcs_value_tables() -> None:
    from supervisor.io.codes import status_codes
    from supervisor.model import Mode, Module, SupState

    c = Contract.load(DBC)
    codes = status_codes(c)
    status = c.by_name["SUP_Status"]

    def table(signal: str) -> dict[str, int]:
        choices = status.get_signal_by_name(signal).choices or {}
        return {str(n): int(k) for k, n in choices.items()}

    assert {m.value.upper(): k for m, k in codes.module.items()} == table("ActiveModule")
    assert {m.value.upper(): k for m, k in codes.mode.items()} == table("FormationMode")
    assert {s.name: k for s, k in codes.state.items()} == table("SupState")
    assert {s.name: int(s) for s in SupState} == table("SupState")
    assert {r.upper(): k for r, k in codes.role.items()} == table("Role")
    assert codes.module[Module.BLEND] == 4 and codes.mode[Mode.MAINTAIN] == 2
    assert codes.operator[2] == "agent-off"


def test_a_dbc_without_a_code_the_supervisor_needs_is_refused(tmp_path: Path) -> None:
    from supervisor.io.codes import status_codes

    text = DBC.read_text().replace(' 4 "BLEND"', "")
    assert text != DBC.read_text()
    (tmp_path / "x.dbc").write_text(text)
    with pytest.raises(ContractError, match=r"SUP_Status\.ActiveModule: .* no BLEND"):
        status_codes(Contract.load(tmp_path / "x.dbc"))
