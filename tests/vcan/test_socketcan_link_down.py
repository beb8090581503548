"""A SocketCAN interface that goes down under a running IO manager (issue 11, item 2).

A socket binds to a down interface without complaint and every send then fails: the IO
manager must not reopen it every tick. On real SocketCAN (vcan3, brought down and up with
``ip link``) a 20 Hz control loop keeps ticking, the outage is one log line, and the bus is
back within one back-off step of the interface's return.
"""

from __future__ import annotations

import logging
import subprocess
import time

import pytest
from vcan_tools import require_interface, tool

from supervisor.faults import fault_signals, fault_values
from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager

pytestmark = pytest.mark.vcan

NO_FAULTS = fault_values(fault_signals(Contract.load().by_name["SUP_Status"]), set())

STATUS: dict[str, float] = {"SupState": 1, "ActiveModule": 0, "FormationMode": 0, **NO_FAULTS,
          "LeaderId": 31, "AircraftId": 1, "Role": 0}
BACKOFF_MAX = 2.0


def ip_link(channel: str, state: str) -> None:
    subprocess.run([tool("ip"), "link", "set", channel, state], check=True, timeout=20)


def run_loop(m: IOManager, seconds: float, ticks: list[float]) -> None:
    """A 20 Hz control loop's IO work: service, then one send; tick durations in ``ticks``."""
    end = time.monotonic() + seconds
    while (now := time.monotonic()) < end:
        m.service(now)
        m.send("SUP_Status", STATUS)
        ticks.append(time.monotonic() - now)
        time.sleep(max(0.0, 0.05 - (time.monotonic() - now)))


def test_interface_down_then_up(caplog: pytest.LogCaptureFixture) -> None:
    ch = require_interface("vcan3")
    caplog.set_level(logging.INFO, logger="supervisor.io")
    ticks: list[float] = []
    m = IOManager(Contract.load(), BusConfig("socketcan", ch), backoff_s=(0.2, BACKOFF_MAX))
    try:
        assert m.start()
        run_loop(m, 1.0, ticks)
        assert m.counters["tx_failures"] == 0
        ip_link(ch, "down")
        try:
            run_loop(m, 8.0, ticks)
            down = [r.getMessage() for r in caplog.records]
            assert not m.health.up
            assert len(down) == 1 and "down" in down[0], down
            assert m.health.restarts == 0  # a down interface is never "reopened"
            assert m.counters["open_failures"] <= 8.0 / 0.2
        finally:
            ip_link(ch, "up")
        back = time.monotonic()
        while not any("back after" in r.getMessage() for r in caplog.records):
            run_loop(m, 0.1, ticks)
            assert time.monotonic() - back < BACKOFF_MAX + 1.0, "not back in one back-off step"
        assert m.health.up and m.health.restarts == 1
        print(f"ticks {len(ticks)}, slowest {max(ticks) * 1000:.1f} ms, log lines "
              f"{len(caplog.records)}, open attempts {m.counters['open_failures'] + 1}")
        assert max(ticks) < 0.05 * 4  # UML is slow; no tick stalls on the reopen
    finally:
        m.shutdown()
