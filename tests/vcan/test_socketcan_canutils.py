"""python-can's SocketCAN backend against the kernel and can-utils, on real vcan interfaces.

What these prove that the virtual-bus tests cannot: kernel receive filters (ids and masks,
standard and extended) are installed and applied by the kernel; frames cross between
processes through the kernel; the project DBC decodes what a real candump log holds.
"""

from __future__ import annotations

import re
import subprocess
import sys

import can
import pytest
from vcan_tools import DBC, load_db, parse_candump_line

pytestmark = pytest.mark.vcan


def _recv_all(bus: can.BusABC, quiet_s: float = 0.5) -> list[can.Message]:
    """Every frame until the bus has been quiet for ``quiet_s``."""
    out = []
    while (msg := bus.recv(quiet_s)) is not None:
        out.append(msg)
    return out


def test_cansend_frames_pass_kernel_filters(vcan0, cansend):
    filters = [
        {"can_id": 0x100, "can_mask": 0x7FF, "extended": False},  # exactly 0x100
        {"can_id": 0x200, "can_mask": 0x7F0, "extended": False},  # 0x200..0x20F
        {"can_id": 0x1ABCDE00, "can_mask": 0x1FFFFF00, "extended": True},
    ]
    with can.Bus(interface="socketcan", channel=vcan0, can_filters=filters) as bus:
        for frame in ("100#0102030405060708", "101#FF", "123#11", "20A#CAFE", "210#00",
                      "1ABCDE42#DEADBEEF", "1ABCDF42#00", "100#"):
            cansend(vcan0, frame)
        got = _recv_all(bus)
    seen = [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got]
    assert seen == [
        (0x100, False, bytes.fromhex("0102030405060708")),
        (0x20A, False, b"\xca\xfe"),
        (0x1ABCDE42, True, bytes.fromhex("DEADBEEF")),
        (0x100, False, b""),
    ]
    assert all(m.channel == vcan0 and not m.is_error_frame for m in got)


def test_python_can_send_is_seen_by_candump(vcan0, candump):
    dump = candump(vcan0)
    sent = [
        can.Message(arbitration_id=0x090, data=bytes(range(8)), is_extended_id=False),
        can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False),
        can.Message(arbitration_id=0x18FF1234, data=b"\xaa\xbb\xcc", is_extended_id=True),
    ]
    with can.Bus(interface="socketcan", channel=vcan0) as bus:
        for msg in sent:
            bus.send(msg)
    frames = dump.frames(len(sent))
    assert [(f.channel, f.arbitration_id, f.data) for f in frames] == [
        (vcan0, m.arbitration_id, bytes(m.data)) for m in sent
    ]
    # candump -L writes extended ids with 8 hex digits, standard ones with 3.
    assert [f.line.split()[-1].split("#")[0] for f in frames] == ["090", "123", "18FF1234"]


def test_candump_filters_by_id(vcan0, candump, cansend):
    dump = candump(vcan0, "100:7FF")
    for frame in ("101#01", "100#02", "300#03", "100#04"):
        cansend(vcan0, frame)
    assert [f.data for f in dump.frames(2)] == [b"\x02", b"\x04"]


def test_candump_log_decodes_with_cantools_cli(vcan0, candump):
    db = load_db()
    pos = db.get_message_by_name("AP_Position")
    kin = db.get_message_by_name("AP_Kinematics")
    dump = candump(vcan0)
    with can.Bus(interface="socketcan", channel=vcan0) as bus:
        bus.send(can.Message(arbitration_id=pos.frame_id, is_extended_id=False,
                             data=pos.encode({"Latitude": 43.5612345, "Longitude": 1.4801234})))
        bus.send(can.Message(arbitration_id=kin.frame_id, is_extended_id=False,
                             data=kin.encode({"Altitude": 612.4, "GroundSpeed": 23.45,
                                              "Course": 271.5, "VerticalSpeed": -1.25})))
    log = "\n".join(f.line for f in dump.frames(2)) + "\n"
    proc = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line",
                           str(DBC)], input=log, capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    decoded = _parse_cantools_lines(proc.stdout)
    assert [name for name, _ in decoded] == ["AP_Position", "AP_Kinematics"], proc.stdout
    assert decoded[0][1] == pytest.approx({"Latitude": 43.5612345, "Longitude": 1.4801234},
                                          abs=1e-7)
    assert decoded[1][1] == pytest.approx({"Altitude": 612.4, "GroundSpeed": 23.45,
                                           "Course": 271.5, "VerticalSpeed": -1.25}, abs=1e-6)


def _parse_cantools_lines(text: str) -> list[tuple[str, dict[str, float]]]:
    """``cantools decode --single-line`` output as (frame name, {signal: value})."""
    out = []
    for line in text.splitlines():
        m = re.search(r":: (\w+)\((.*)\)$", line)
        assert m is not None, f"not a decoded frame: {line!r}"
        sigs = dict(re.findall(r"(\w+): (-?[0-9.eE+-]+)", m.group(2)))
        out.append((m.group(1), {k: float(v) for k, v in sigs.items()}))
    return out


def test_cantools_decodes_candump_lines_like_python_can_sent(vcan0, candump):
    """Round trip encode -> kernel -> candump text -> decode keeps every signal."""
    db = load_db()
    att = db.get_message_by_name("AP_Attitude")
    values = {"Roll": -12.34, "Pitch": 5.67, "TrueHeading": 359.99, "Airspeed": 21.0}
    dump = candump(vcan0)
    with can.Bus(interface="socketcan", channel=vcan0) as bus:
        bus.send(can.Message(arbitration_id=att.frame_id, data=att.encode(values),
                             is_extended_id=False))
    (frame,) = dump.frames(1)
    assert parse_candump_line(frame.line) == frame
    decoded = att.decode(frame.data)
    assert decoded == pytest.approx(values, abs=1e-9)


def test_cangw_routes_between_buses(vcan0, vcan1, cansend):
    cangw = subprocess.run(["cangw", "-A", "-s", vcan0, "-d", vcan1, "-e", "-f", "100:7FF"],
                           capture_output=True, text=True, timeout=20, check=False)
    assert cangw.returncode == 0, cangw.stderr
    try:
        with can.Bus(interface="socketcan", channel=vcan1) as bus:
            cansend(vcan0, "100#1122")
            cansend(vcan0, "101#33")  # not routed: the gateway filter takes 0x100 only
            got = _recv_all(bus)
        assert [(m.arbitration_id, bytes(m.data), m.channel) for m in got] == [
            (0x100, b"\x11\x22", vcan1)
        ]
    finally:
        subprocess.run(["cangw", "-F"], capture_output=True, timeout=20, check=False)
