"""The IO manager on a real SocketCAN bus: can-utils in, typed values out, and back.

Frames come from ``cansend``/``cangen`` (other processes, through the kernel), so this checks
the manager's kernel receive filters, its receive thread, end-to-end protection on the wire and
its behaviour under a flood, none of which python-can's in-process virtual bus can show.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from functools import partial

import pytest
from cantools.database.can import Database
from vcan_tools import DBC, load_db, tool

from supervisor.faults import fault_signals, fault_values
from supervisor.io import e2e
from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager, Received

pytestmark = pytest.mark.vcan

WAIT_S = 20.0  # generous: system calls are slow under User-Mode Linux


def wait_for(cond: Callable[[], object], what: str, timeout: float = WAIT_S) -> None:
    """Poll ``cond`` until it is truthy; fail naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout}s waiting for {what}")
        time.sleep(0.01)


def hexframe(frame_id: int, data: bytes) -> str:
    """The ``cansend`` spelling of a standard frame."""
    return f"{frame_id:03X}#{data.hex().upper()}"


@pytest.fixture
def manager(vcan0: str) -> Iterator[IOManager]:
    """A started IO manager on vcan0 with the shipped contract and kernel filters."""
    with IOManager(Contract.load(), BusConfig(interface="socketcan", channel=vcan0),
                   clock=time.monotonic) as m:
        assert m.health.up, m.health
        yield m


@pytest.fixture
def db() -> Database:
    """The project DBC, for encoding what can-utils sends."""
    return load_db()


def test_cansend_position_is_decoded_into_typed_values(manager, vcan0, cansend, db):
    pos = db.get_message_by_name("AP_Position")
    kin = db.get_message_by_name("AP_Kinematics")
    t_before = time.monotonic()
    cansend(vcan0, hexframe(pos.frame_id, pos.encode({"Latitude": 43.5612345,
                                                     "Longitude": -1.4801234})))
    cansend(vcan0, hexframe(kin.frame_id, kin.encode({"Altitude": 612.4, "GroundSpeed": 23.45,
                                                     "Course": 271.5,
                                                     "VerticalSpeed": -1.25})))
    wait_for(lambda: manager.latest("AP_Kinematics") is not None, "AP_Kinematics")
    rec = manager.latest("AP_Position")
    assert isinstance(rec, Received)
    assert rec.name == "AP_Position" and rec.seq == 1
    assert rec.values == pytest.approx({"Latitude": 43.5612345, "Longitude": -1.4801234},
                                       abs=1e-7)
    assert all(isinstance(v, float | int) for v in rec.values.values())
    assert t_before <= rec.t <= time.monotonic()
    assert manager.latest("AP_Kinematics").values == pytest.approx(
        {"Altitude": 612.4, "GroundSpeed": 23.45, "Course": 271.5, "VerticalSpeed": -1.25},
        abs=1e-6)
    c = manager.counters
    assert c["rx_frames"] == 2 and c["rx_bad_total"] == 0


def test_bad_frames_from_cansend_are_counted_not_used(manager, vcan0, cansend, db):
    pos = db.get_message_by_name("AP_Position")
    good = pos.encode({"Latitude": 10.0, "Longitude": 20.0})
    cansend(vcan0, hexframe(pos.frame_id, good))
    cansend(vcan0, hexframe(pos.frame_id, good[:6]))  # too short
    cansend(vcan0, "100#00000080FFFFFF7F")  # Latitude -214.7 deg: out of range
    cansend(vcan0, "100#R")  # remote frame
    wait_for(lambda: manager.counters["rx_bad_total"] == 3, "three rejected frames")
    c = manager.counters
    assert (c["rx_bad_bad_length"], c["rx_bad_out_of_range"], c["rx_bad_remote_frame"]) == (1, 1, 1)
    assert c["rx_frames"] == 1
    assert manager.latest("AP_Position").values == pytest.approx(
        {"Latitude": 10.0, "Longitude": 20.0})


def test_kernel_filters_keep_foreign_ids_out(vcan0, cansend):
    """With kernel filters the manager never even sees ids outside the contract."""
    counts = {}
    for kernel_filters in (True, False):
        cfg = BusConfig(interface="socketcan", channel=vcan0, kernel_filters=kernel_filters)
        with IOManager(Contract.load(), cfg) as m:
            for frame in ("7FF#01", "123#02", "18FF0000#03", "101#0000000000000000"):
                cansend(vcan0, frame)
            wait_for(partial(m.latest, "AP_Kinematics"), "AP_Kinematics")
            counts[kernel_filters] = m.counters["rx_bad_unknown_id"]
    assert counts == {True: 0, False: 3}


def test_operator_commands_with_e2e_from_cansend_are_all_queued(manager, vcan0, cansend):
    sender = Contract.load()  # its own transmit counters, like the radio's
    name = "GND_OperatorCommand"
    for seq in range(3):
        fid, data = sender.encode(name, {"Sequence": 100 + seq, "Argument": 7,
                                         "TargetAircraft": 2, "Command": 3})
        cansend(vcan0, hexframe(fid, data))
    corrupt = bytearray(data)
    corrupt[4] ^= 0x01
    cansend(vcan0, hexframe(fid, bytes(corrupt)))
    wait_for(lambda: manager.counters["rx_bad_crc"] == 1, "the corrupt frame")
    events = manager.events(name)
    assert [e.values["Sequence"] for e in events] == [100, 101, 102]
    assert all(e.values["Command"] == 3 and e.values["TargetAircraft"] == 2 for e in events)
    assert manager.events(name) == []


def test_sent_status_is_seen_by_candump_and_decodes(manager, vcan0, candump, db):
    dump = candump(vcan0)
    status = db.get_message_by_name("SUP_Status")
    faults = fault_signals(status)
    values = {"Role": 1, "AircraftId": 3, "LeaderId": 1, "FormationMode": 2, "ActiveModule": 1,
              "SupState": 4, **fault_values(faults, {"tx_failing", "collision_avoidance"})}
    assert manager.send("SUP_Status", values)
    assert manager.send("SUP_Status", {**values, **fault_values(faults, set())})
    frames = dump.frames(2)
    assert [f.arbitration_id for f in frames] == [status.frame_id] * 2
    decoded = [status.decode(f.data, decode_choices=False) for f in frames]
    assert {k: decoded[0][k] for k in values} == values
    assert all(decoded[1][sig] == 0 for sig in faults.values())
    # End-to-end protection on the wire: CRC-8 over id and payload, counter 0 then 1.
    assert [d["AliveCounter"] for d in decoded] == [0, 1]
    assert [f.data[0] for f in frames] == [e2e.frame_crc(status.frame_id, f.data)
                                           for f in frames]
    # ... and the cantools command line decodes candump's text of it.
    proc = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC)],
                          input="\n".join(f.line for f in frames) + "\n", capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("SUP_Status(") == 2, proc.stdout
    # every fault by name (issue 11): the two set ones FAULT, every other one OK
    first = proc.stdout.splitlines()[0]
    assert "AircraftId: 3" in first, proc.stdout
    assert "FaultTxFailing: FAULT" in first and "FaultCollisionAvoidance: FAULT" in first
    assert "FaultTelemetryStale: OK" in first and "FaultBits" not in first, first
    assert manager.counters["tx_frames"] == 2 and manager.counters["tx_failures"] == 0


def test_flood_does_not_stall_the_20hz_control_loop(manager, vcan0, cansend, db):
    """cangen floods the manager's own id with random payloads while a 20 Hz loop runs."""
    period, duration = 0.05, 3.0
    ticks: list[float] = []
    stop = threading.Event()
    status = {"Role": 1, "AircraftId": 3, "LeaderId": 1, "FormationMode": 2,
              "ActiveModule": 1, "SupState": 4,
              **fault_values(fault_signals(db.get_message_by_name("SUP_Status")), set())}

    def control_loop() -> None:
        t_next = time.monotonic()
        while not stop.is_set():
            now = time.monotonic()
            manager.service(now)
            manager.latest("AP_Position")
            manager.send("SUP_Status", status)
            ticks.append(now)
            t_next += period
            stop.wait(max(0.0, t_next - time.monotonic()))

    # AP_Position (0x100) with random data: some in range, many rejected; plus random ids
    # that the kernel filters drop.
    floods = [subprocess.Popen([tool("cangen"), vcan0, "-g", "0", "-I", "100", "-L", "8",
                                "-D", "r", "-n", "20000"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
              subprocess.Popen([tool("cangen"), vcan0, "-g", "0", "-I", "r", "-n", "20000"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    loop = threading.Thread(target=control_loop, name="control-loop")
    loop.start()
    try:
        time.sleep(duration)
    finally:
        stop.set()
        loop.join(timeout=10)
        for p in floods:
            p.terminate()
            p.wait(timeout=10)
    assert not loop.is_alive()
    c = manager.counters
    flood_seen = c["rx_frames"] + c["rx_bad_total"]
    gaps = [b - a for a, b in itertools.pairwise(ticks)]
    summary = f"{len(ticks)} ticks, max gap {max(gaps):.3f}s, {flood_seen} flood frames, {c}"
    print(summary)
    assert flood_seen > 200, summary  # the flood really reached the manager
    assert c["rx_bad_out_of_range"] > 0 and c["rx_bad_unknown_id"] == 0, summary
    assert len(ticks) >= 0.75 * duration / period, summary
    assert max(gaps) < 1.0, summary
    assert c["tx_frames"] == len(ticks) and c["tx_failures"] == 0, summary
    # The manager is not left behind: a frame sent after the flood is the latest one.
    pos = db.get_message_by_name("AP_Position")
    cansend(vcan0, hexframe(pos.frame_id, pos.encode({"Latitude": 1.25, "Longitude": 2.5})))
    wait_for(lambda: (r := manager.latest("AP_Position")) is not None
             and r.values == pytest.approx({"Latitude": 1.25, "Longitude": 2.5}),
             "the post-flood AP_Position")
    assert manager.health.up
