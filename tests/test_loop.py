"""The control loop: a tick that keeps failing escalates to FAULT and stops the watchdog."""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import pytest

from supervisor.app import Supervisor
from supervisor.config import parse_config
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.loop import FAULT_AFTER_FAILURES, ControlLoop
from supervisor.model import SupState
from supervisor.notify import ServiceNotifier


def _wait_for(cond: Callable[[], bool], what: str, timeout: float = 10.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, what
        time.sleep(0.005)


@pytest.fixture
def rig() -> Iterator[tuple[Supervisor, can.BusABC]]:
    channel = f"loop-{uuid.uuid4().hex[:8]}"
    cfg = parse_config({"aircraft": {"name": "a", "id": 1, "home": [45.0, 27.0, 300.0]},
                        "can": {"interface": "virtual", "channel": channel},
                        "loop": {"rate_hz": 100.0, "heartbeat_hz": 20.0}}, Path("<loop>"))
    io = IOManager(Contract.load(), cfg.can, threaded=False)
    assert io.start()
    sup = Supervisor(cfg, io)
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    yield sup, bus
    sup.shutdown()
    io.shutdown()
    bus.shutdown()


def _states(bus: can.BusABC) -> list[int]:
    contract = Contract.load()
    out = []
    while (msg := bus.recv(0.0)) is not None:
        spec, values = contract.decode(msg.arbitration_id, msg.data, is_extended_id=False)
        if spec.message.name == "SUP_Status":
            out.append(int(values["SupState"]))
    return out


def test_a_tick_that_always_raises_faults_and_stops_the_watchdog(
        rig: tuple[Supervisor, can.BusABC], caplog: pytest.LogCaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    sup, bus = rig
    calls = {"n": 0}

    def broken(now: float) -> None:
        calls["n"] += 1
        raise ZeroDivisionError("a bug in the tick")

    monkeypatch.setattr(sup.state, "update", broken)
    wire: list[str] = []
    notifier = ServiceNotifier("/fake", watchdog_usec=20_000,
                               sender=lambda b: wire.append(b.decode()))
    stop = threading.Event()
    loop = ControlLoop(sup, notifier, rate_hz=100.0, ready_grace_s=0.01, stop=stop)
    thread = threading.Thread(target=loop.run, daemon=True)
    caplog.set_level(logging.INFO, logger="supervisor")
    thread.start()
    try:
        _wait_for(lambda: getattr(loop.stats, "faulted", False), "the loop never escalated")
        pings = notifier.pings
        ticks = calls["n"]
        _wait_for(lambda: loop.stats.ticks >= 40, "the loop stopped running")
        assert notifier.pings == pings, "the watchdog was still pinged after the fault"
        assert calls["n"] == ticks == FAULT_AFTER_FAILURES, "a latched fault does not tick again"
    finally:
        stop.set()
        thread.join(10)
    states = _states(bus)
    assert SupState.FAULT in states
    # the failing ticks say FAULT, never AGENT_OFF (the operator did not switch it off);
    # AGENT_OFF only once the service stops
    first_off = states.index(SupState.AGENT_OFF) if SupState.AGENT_OFF in states else len(states)
    assert all(s == SupState.FAULT for s in states[:first_off]), states
    assert states[:first_off], states
    assert any(m.startswith(f"STATUS=fault: control tick failed {FAULT_AFTER_FAILURES} times")
               for m in wire)
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    with_traceback = [r for r in errors if r.exc_info]
    assert len(with_traceback) == 1 and (
        f"{FAULT_AFTER_FAILURES} times in a row" in with_traceback[0].getMessage())
    assert len(errors) == 2, [r.getMessage() for r in errors]  # the first failure, the fault


def test_a_failure_below_the_bound_releases_one_tick_and_recovers(
        rig: tuple[Supervisor, can.BusABC], caplog: pytest.LogCaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    sup, _ = rig
    real = sup.state.update
    calls = {"n": 0}

    def flaky(now: float) -> None:
        calls["n"] += 1
        if 3 <= calls["n"] <= 5:
            raise RuntimeError("transient")
        real(now)

    monkeypatch.setattr(sup.state, "update", flaky)
    notifier = ServiceNotifier("/fake", watchdog_usec=20_000, sender=lambda b: None)
    stop = threading.Event()
    loop = ControlLoop(sup, notifier, rate_hz=100.0, ready_grace_s=0.01, stop=stop,
                       fault_after=5)
    thread = threading.Thread(target=loop.run, daemon=True)
    caplog.set_level(logging.INFO, logger="supervisor")
    thread.start()
    try:
        _wait_for(lambda: calls["n"] >= 20, "the loop stopped running")
        pings = notifier.pings
        _wait_for(lambda: notifier.pings > pings, "the watchdog pings stopped")
    finally:
        stop.set()
        thread.join(10)
    assert not loop.stats.faulted and loop.stats.tick_errors == 3
    assert loop.stats.consecutive_errors == 0
    assert "recovered after 3 failed ticks" in caplog.text
    assert not any(r.exc_info for r in caplog.records)
