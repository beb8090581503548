"""Fault flags named by the DBC (issue 11, item 8): cantools shows each by name, the Python
side has no second list, and the bits are where FaultBits had them."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from cantools.database.can import Message, Signal

from supervisor.errors import ContractError
from supervisor.faults import fault_name, fault_signals, fault_values
from supervisor.io.contract import Contract

REPO = Path(__file__).resolve().parents[1]
DBC = REPO / "can_dbc" / "uav_formation.dbc"
#: FaultBits as app.py defined it before issue 11: the wire format must not change
OLD_BITS = {"telemetry_stale": 0, "leader_stale": 1, "tx_failing": 2, "bus_down": 3,
            "rules_fallback": 4, "rules_reload_failed": 5, "geofence": 6, "low_battery": 7,
            "collision_avoidance": 8, "link_degraded": 9, "agent_off": 10, "no_gps_time": 11}


def test_names_come_from_the_signals() -> None:
    assert fault_name("FaultTelemetryStale") == "telemetry_stale"
    assert fault_name("FaultNoGpsTime") == "no_gps_time"
    status = Contract.load().by_name["SUP_Status"]
    faults = fault_signals(status)
    assert list(faults)[:12] == list(OLD_BITS)
    for name, sig in faults.items():
        s = status.get_signal_by_name(sig)
        assert s.start == 24 + list(faults).index(name), name
        assert s.choices is not None and {int(k): str(v) for k, v in s.choices.items()} == {
            0: "OK", 1: "FAULT"}
        assert s.comment, name
    assert "peer_implausible" in faults
    for name, bit in OLD_BITS.items():
        assert status.get_signal_by_name(faults[name]).start == 24 + bit


def test_every_fault_the_supervisor_raises_is_in_the_dbc() -> None:
    raised = set(re.findall(r'faults\.add\("([a-z_]+)"\)', (REPO / "supervisor" / "app.py")
                            .read_text()))
    assert len(raised) >= 10
    assert raised <= set(fault_signals(Contract.load().by_name["SUP_Status"]))


def test_cantools_decode_names_every_fault() -> None:
    c = Contract.load()
    faults = fault_signals(c.by_name["SUP_Status"])
    fid, data = c.encode("SUP_Status", {
        "SupState": 3, "ActiveModule": 5, "FormationMode": 5, "LeaderId": 0, "AircraftId": 2,
        "Role": 2, **fault_values(faults, {"telemetry_stale", "no_gps_time"})})
    line = f"(0.0) can0 {fid:03X}#{data.hex().upper()}\n"
    proc = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                           str(DBC)], input=line, capture_output=True, text=True, timeout=120,
                          check=True)
    out = proc.stdout
    assert "FaultTelemetryStale: FAULT" in out and "FaultNoGpsTime: FAULT" in out, out
    for sig in faults.values():
        assert f"{sig}: " in out, sig
    assert out.count(": FAULT") == 2


def test_a_wide_fault_signal_is_refused() -> None:
    wide = Message(0x90, "SUP_Status", 8, [Signal("FaultBits", 24, 16)])
    with pytest.raises(ContractError, match="FaultBits: a fault signal must be 1 bit"):
        fault_signals(wide)
    with pytest.raises(ContractError, match="no Fault"):
        fault_signals(Message(0x90, "SUP_Status", 8, [Signal("Role", 0, 2)]))
