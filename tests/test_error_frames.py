"""SocketCAN error frames (issue 11, item 7): named by class with their detail bytes, one
line per class when first seen then a periodic summary (never a flood), counted per class,
and a bus-off as its own ERROR line and the ``bus_off`` fault."""

from __future__ import annotations

import logging
import time

import can
import pytest

from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.errframes import (
    CAN_ERR_BUSERROR,
    CAN_ERR_BUSOFF,
    CAN_ERR_CNT,
    CAN_ERR_CRTL,
    CAN_ERR_PROT,
    CAN_ERR_RESTARTED,
    CAN_ERR_TRX,
    ErrorFrameLog,
    decode_error_frame,
)
from supervisor.io.manager import IOManager


def error_frame(bits: int, data: bytes = bytes(8)) -> can.Message:
    return can.Message(arbitration_id=bits, data=data, is_error_frame=True,
                       is_extended_id=False)


def test_classes_and_detail_bytes_are_named() -> None:
    # error-passive controller, a stuff error in the data field, CAN-H open, counters
    f = decode_error_frame(CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_TRX | CAN_ERR_BUSERROR
                           | CAN_ERR_CNT, bytes([0, 0x30, 0x84, 0x0A, 0x04, 0, 136, 5]))
    assert f.classes == ("controller", "protocol", "transceiver", "bus_error")
    assert f.describe("controller") == ("controller problem (RX error-passive, TX "
                                        "error-passive)")
    assert f.describe("protocol") == ("protocol violation (bit stuffing error, on "
                                      "transmission, at data field)")
    assert f.describe("transceiver") == "transceiver problem (CAN-H not connected)"
    assert f.counters_text == "TX errors 136, RX errors 5"
    assert decode_error_frame(CAN_ERR_BUSOFF, b"").classes == ("bus_off",)
    assert decode_error_frame(0x0, b"").classes == ("unspecified",)


def test_a_flood_is_one_line_per_class_then_a_summary(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="t.err")
    log = ErrorFrameLog(logging.getLogger("t.err"), summary_interval_s=30.0)
    frame = decode_error_frame(CAN_ERR_PROT | CAN_ERR_BUSERROR, bytes([0, 0, 0x02, 0x08]))
    for i in range(10_000):
        log.record(frame, now=i * 0.001)
        assert log.summarize(now=i * 0.001) is None
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2, lines
    assert lines[0].startswith("CAN error frame: protocol violation (frame format error, "
                               "at CRC sequence) (first of its kind")
    assert lines[1].startswith("CAN error frame: bus error (first of its kind")
    summary = log.summarize(now=30.5)
    assert summary == ("CAN error frames in the last 30 s or more: protocol 9999, "
                       "bus_error 9999")
    assert log.summarize(now=61.0) is None  # nothing new: no line
    assert log.counts["protocol"] == 10_000 and log.counts["bus_off"] == 0
    assert len(caplog.records) == 3


def test_bus_off_is_an_error_line_each_time_at_most_every_10_s(
        caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="t.off")
    log = ErrorFrameLog(logging.getLogger("t.off"))
    for k in range(3):  # a controller restarting every 100 ms
        log.record(decode_error_frame(CAN_ERR_BUSOFF, b""), now=k * 0.2)
        log.record(decode_error_frame(CAN_ERR_RESTARTED, b""), now=k * 0.2 + 0.1)
    off = [r for r in caplog.records if "bus-off (number" in r.getMessage()]
    assert len(off) == 1 and off[0].levelno == logging.ERROR
    assert "CAN bus-off (number 1 since start)" in off[0].getMessage()
    restarted = [r for r in caplog.records if "restarted after bus-off" in r.getMessage()]
    assert len(restarted) == 1 and restarted[0].levelno == logging.WARNING
    log.record(decode_error_frame(CAN_ERR_BUSOFF, b""), now=11.0)
    off = [r for r in caplog.records if "bus-off (number" in r.getMessage()]
    assert len(off) == 2 and "number 4 since start" in off[1].getMessage()
    assert "(2 similar suppressed" in off[1].getMessage()


def test_io_manager_counts_per_class_and_tracks_bus_off(
        caplog: pytest.LogCaptureFixture) -> None:
    channel = f"errframes-{time.monotonic_ns()}"
    sender = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    m = IOManager(Contract.load(), BusConfig("virtual", channel), threaded=False)
    caplog.set_level(logging.INFO, logger="supervisor.io")
    try:
        assert m.start()
        for _ in range(500):
            sender.send(error_frame(CAN_ERR_PROT | CAN_ERR_BUSERROR))
        sender.send(error_frame(CAN_ERR_BUSOFF | CAN_ERR_CRTL, bytes([0, 0x20, 0, 0])))
        m.poll()
        c = m.counters
        assert c["rx_error_protocol"] == 500 and c["rx_error_bus_error"] == 500
        assert c["rx_error_bus_off"] == 1 and c["rx_error_controller"] == 1
        assert c["rx_error_no_ack"] == 0 and c["rx_bad_error_frame"] == 501
        assert m.health.in_bus_off and m.health.bus_off == 1
        assert len(caplog.records) <= 4, [r.getMessage() for r in caplog.records]
        assert any(r.levelno == logging.ERROR and "CAN bus-off" in r.getMessage()
                   for r in caplog.records)
        sender.send(error_frame(CAN_ERR_RESTARTED))
        m.poll()
        assert not m.health.in_bus_off and m.health.bus_off == 1
    finally:
        m.shutdown()
        sender.shutdown()


def test_the_controllers_states_are_each_told_once(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="t.ctrl")
    log = ErrorFrameLog(logging.getLogger("t.ctrl"))
    states = [0x04, 0x04, 0x10, 0x10, 0x40, 0x04, 0x10, 0x40] * 50  # warning, passive, active
    for k, byte in enumerate(states):
        log.record(decode_error_frame(CAN_ERR_CRTL, bytes([0, byte])), now=k * 0.01)
    lines = [r.getMessage() for r in caplog.records]
    assert [line.split(" (first")[0] for line in lines] == [
        "CAN error frame: controller problem (RX error warning)",
        "CAN error frame: controller problem (RX error-passive)",
        "CAN error frame: controller problem (back to error-active)"]
    assert log.counts["controller"] == len(states)
