"""The IO manager: bad input is counted by kind and dropped, good input always delivered,
and a failing bus is reopened with back-off while the caller keeps running."""

from __future__ import annotations

import itertools
import logging
import random
import time
from collections import Counter
from collections.abc import Iterator
from typing import Any

import can
import pytest

from supervisor.faults import fault_signals, fault_values
from supervisor.io import manager as manager_mod
from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager


@pytest.fixture
def channel(request: pytest.FixtureRequest) -> str:
    return f"test-{request.node.name}-{time.monotonic_ns()}"


@pytest.fixture
def sender(channel: str) -> Iterator[can.BusABC]:
    bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    yield bus
    bus.shutdown()
NO_FAULTS = fault_values(fault_signals(Contract.load().by_name["SUP_Status"]), set())



def random_values(c: Contract, name: str, rng: random.Random) -> dict[str, float]:
    m = c.by_name[name]
    out: dict[str, float] = {}
    for s in m.signals:
        if s.name in ("CRC", "AliveCounter"):
            continue
        lo, hi = float(s.minimum), float(s.maximum)
        raw = rng.uniform(lo, hi)
        out[s.name] = round(raw / s.scale) * s.scale if s.scale >= 1 else raw
        out[s.name] = min(max(out[s.name], lo), hi)
        if s.length <= 8 and s.scale == 1:
            out[s.name] = float(rng.randint(int(lo), int(hi)))
    return out


def frame(fid: int, data: bytes, **kw: Any) -> can.Message:
    return can.Message(arbitration_id=fid, data=data, is_extended_id=False, **kw)


def test_fuzz_thousands_of_random_and_mutated_frames(channel: str, sender: can.BusABC) -> None:
    rng = random.Random(1234)
    tx = Contract.load()
    scratch = Contract.load()  # encodes frames the receiver never sees whole (counters)
    rx = Contract.load()
    m = IOManager(rx, BusConfig("virtual", channel, kernel_filters=False), threaded=False)
    m.start()
    names = list(tx.by_name)
    expected: Counter[str] = Counter()
    delivered: Counter[str] = Counter()
    try:
        for i in range(6000):
            name = rng.choice(names)
            protected = rx.specs[rx.frame_id(name)].protected
            kind = rng.choice(["good"] * 4 + ["length", "unknown", "error", "remote", "random",
                                                "range"] + (["crc", "repeat"] if protected else []))
            enc = tx if kind in ("good", "crc", "repeat") else scratch
            fid, data = enc.encode(name, random_values(tx, name, rng))
            if kind == "good":
                sender.send(frame(fid, data))
                delivered[name] += 1
            elif kind == "length":
                n = rng.choice([0, 1, 5, 7])
                sender.send(frame(fid, data[:n]))
                expected["bad_length"] += 1
            elif kind == "unknown":
                uid = rng.choice([0x000, 0x7FF, 0x3AB, 0x150, 0x5A5])
                assert uid not in rx.specs  # (0x240 became RADIO_PeerIntent00)
                sender.send(frame(uid, data))
                expected["unknown_id"] += 1
            elif kind == "error":
                sender.send(can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8)))
                expected["error_frame"] += 1
            elif kind == "remote":
                sender.send(can.Message(arbitration_id=fid, is_remote_frame=True, dlc=8,
                                        is_extended_id=False))
                expected["remote_frame"] += 1
            elif kind == "random":
                # random bytes under an unprotected telemetry id: either decodes in range,
                # or is out of range; protected ids: CRC (1 in 256 chance of a valid one)
                tid = rng.choice([0x100, 0x101, 0x102, 0x103])
                payload = bytes(rng.getrandbits(8) for _ in range(8))
                sender.send(frame(tid, payload))
                try:
                    scratch.decode(tid, payload)
                    delivered[rx.specs[tid].message.name] += 1
                except Exception as exc:
                    expected[getattr(exc, "kind", "decode")] += 1
            elif kind == "range":
                bad = bytearray(tx.encode("AP_Kinematics", random_values(tx, "AP_Kinematics",
                                                                         rng))[1])
                bad[4:6] = (65535).to_bytes(2, "little")  # course 655.35 deg
                sender.send(frame(0x101, bytes(bad)))
                expected["out_of_range"] += 1
            elif kind == "crc":
                bad = bytearray(data)
                bad[rng.randrange(1, 8)] ^= rng.randrange(1, 256)
                sender.send(frame(fid, bytes(bad)))
                expected["crc"] += 1
                # the receiver never saw this counter value; send the real frame too
                sender.send(frame(fid, data))
                delivered[name] += 1
            elif kind == "repeat":
                sender.send(frame(fid, data))
                sender.send(frame(fid, data))
                delivered[name] += 1
                expected["counter"] += 1
            if i % 50 == 0:
                m.poll()
        m.poll()
        counters = m.counters
        for kind, n in expected.items():
            assert counters[f"rx_bad_{kind}"] == n, kind
        assert counters["rx_bad_total"] == sum(expected.values())
        assert counters["rx_frames"] == sum(delivered.values())
        for name, n in delivered.items():
            rec = m.latest(name)
            assert rec is not None and rec.seq == n, name
    finally:
        m.shutdown()


def test_kernel_filters_cover_exactly_the_contract() -> None:
    from supervisor.io.bus import _filters

    c = Contract.load()
    fs = _filters(c.frame_ids)
    assert len(fs) < len(c.frame_ids)  # the peer blocks are merged into masks

    def passes(fid: int) -> bool:
        return any(fid & f["can_mask"] == f["can_id"] & f["can_mask"] for f in fs)

    assert all(passes(fid) for fid in c.frame_ids)
    assert not any(passes(fid) for fid in range(0x800) if fid not in c.specs)


def test_software_backends_count_foreign_ids_and_drain_past_them(
        channel: str, sender: can.BusABC) -> None:
    m = IOManager(Contract.load(), BusConfig("virtual", channel), threaded=False)
    m.start()
    try:
        sender.send(frame(0x3AB, bytes(8)))
        sender.send(frame(0x7FF, bytes(8)))
        tx = Contract.load()
        sender.send(frame(*tx.encode("RADIO_PeerMotion07", {"Altitude": 100, "Course": 90,
                                                            "GroundSpeed": 20,
                                                            "TimeOfValidity": 5})))
        m.poll()
        assert m.counters["rx_bad_unknown_id"] == 2
        rec = m.latest("RADIO_PeerMotion07")
        assert rec is not None and rec.peer_id == 7
    finally:
        m.shutdown()


def test_threaded_receive_keeps_latest_and_queues_every_operator_command(
        channel: str, sender: can.BusABC) -> None:
    tx = Contract.load()
    with IOManager(Contract.load(), BusConfig("virtual", channel)) as m:
        for seq in range(10):
            sender.send(frame(*tx.encode("GND_OperatorCommand", {
                "Command": 3, "TargetAircraft": 255, "Argument": 0, "Sequence": seq})))
            sender.send(frame(*tx.encode("AP_Position", {"Latitude": 45 + seq * 1e-4,
                                                         "Longitude": 28.0})))
        deadline = time.monotonic() + 5
        while (m.latest("AP_Position") is None or m.latest("AP_Position").seq < 10) \
                and time.monotonic() < deadline:  # type: ignore[union-attr]
            time.sleep(0.01)
        latest = m.latest("AP_Position")
        assert latest is not None and latest.values["Latitude"] == pytest.approx(45.0009)
        assert [e.values["Sequence"] for e in m.events("GND_OperatorCommand")] == list(range(10))
        assert m.events("GND_OperatorCommand") == []


class FlakyBus(can.BusABC):
    """A bus that can be made to fail on receive and send, like an interface going down."""

    instances: list[FlakyBus] = []  # noqa: RUF012

    def __init__(self, channel: str = "flaky", **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.broken = False
        self.sent: list[can.Message] = []
        FlakyBus.instances.append(self)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.broken:
            raise can.CanOperationError("Network is down", error_code=100)
        time.sleep(min(timeout or 0.0, 0.01))
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.broken:
            raise can.CanOperationError("Network is down", error_code=100)
        self.sent.append(msg)


def test_bus_going_down_is_counted_and_reopened_with_backoff(
        monkeypatch: pytest.MonkeyPatch) -> None:
    FlakyBus.instances.clear()
    opens: list[float] = []
    fail_opens = {"n": 2}
    clock = {"t": 0.0}

    def fake_open(config: BusConfig, ids: Any = None) -> can.BusABC:
        opens.append(clock["t"])
        if len(opens) > 1 and fail_opens["n"] > 0:
            fail_opens["n"] -= 1
            from supervisor.errors import BusError
            raise BusError("cannot open CAN interface 'flaky': No such device")
        return FlakyBus()

    monkeypatch.setattr(manager_mod, "open_bus", fake_open)
    m = IOManager(Contract.load(), BusConfig("flaky", "x"), clock=lambda: clock["t"],
                  threaded=False, backoff_s=(0.5, 4.0))
    m.start()
    status = {"SupState": 1, "ActiveModule": 0, "FormationMode": 0, **NO_FAULTS,
              "LeaderId": 31, "AircraftId": 1, "Role": 0}
    try:
        assert m.send("SUP_Status", status)
        FlakyBus.instances[0].broken = True
        assert not m.send("SUP_Status", status)  # fails, bus marked down, no exception
        assert not m.health.up and "Network is down" in (m.health.last_error or "")
        for step in range(100):  # 10 s of control ticks at 10 Hz
            clock["t"] = step * 0.1
            m.service(clock["t"])
            m.poll()
            m.send("SUP_Status", status)
        assert m.health.up and m.health.restarts == 1
        assert m.counters["open_failures"] == 2
        gaps = [b - a for a, b in itertools.pairwise(opens[1:])]
        assert gaps == sorted(gaps) and gaps[-1] > gaps[0]  # back-off grows
        assert m.counters["tx_failures"] >= 2
        assert FlakyBus.instances[-1].sent, "sending resumed on the reopened bus"
    finally:
        m.shutdown()
        for b in FlakyBus.instances:
            b.shutdown()


def test_receive_failure_in_thread_is_reported_not_raised(monkeypatch: pytest.MonkeyPatch) -> None:
    FlakyBus.instances.clear()
    monkeypatch.setattr(manager_mod, "open_bus", lambda config, ids=None: FlakyBus())
    m = IOManager(Contract.load(), BusConfig("flaky", "x"))
    m.start()
    try:
        FlakyBus.instances[0].broken = True
        deadline = time.monotonic() + 3
        while m.health.up and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not m.health.up
        m.service(time.monotonic() + 10)  # past the back-off: reopens on a fresh bus
        assert m.health.up and m.health.restarts == 1
    finally:
        m.shutdown()
        for b in FlakyBus.instances:
            b.shutdown()


def test_unopenable_interface_does_not_raise_and_shutdown_is_idempotent() -> None:
    m = IOManager(Contract.load(), BusConfig("socketcan", "does-not-exist0"), threaded=False)
    assert m.start() is False
    assert not m.health.up and "does-not-exist0" in (m.health.last_error or "")
    assert m.send("SUP_Counters", {"RxBadFrames": 0, "TxFailures": 0, "BusRestarts": 0,
                                   "RuleFaults": 0}) is False
    m.shutdown()
    m.shutdown()


def test_interface_down_for_a_minute_logs_a_handful_of_lines(
        caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 11: a socket opens on a SocketCAN interface that is down, and every send then
    fails. The outage is one line when it starts, a reminder every 30 s and one when the bus
    works again; the back-off applies although every open succeeds; the bus is back within
    one back-off step of the interface's return."""
    FlakyBus.instances.clear()
    clock = {"t": 0.0}
    iface = {"up": True}

    def opens_even_when_down(config: BusConfig, ids: Any = None) -> can.BusABC:
        bus = FlakyBus()
        bus.broken = not iface["up"]
        return bus

    monkeypatch.setattr(manager_mod, "open_bus", opens_even_when_down)
    m = IOManager(Contract.load(), BusConfig("flaky", "x"), clock=lambda: clock["t"],
                  threaded=False)
    m.start()
    status: dict[str, float] = {"SupState": 1, "ActiveModule": 0, "FormationMode": 0,
                                **NO_FAULTS, "LeaderId": 31, "AircraftId": 1, "Role": 0}
    caplog.set_level(logging.DEBUG, logger="supervisor.io")
    try:
        iface["up"] = False
        FlakyBus.instances[0].broken = True
        for step in range(600):  # a minute of control ticks at 10 Hz, interface down
            clock["t"] = step * 0.1
            m.service(clock["t"])
            m.poll()
            m.send("SUP_Status", status)
        lines = [r for r in caplog.records if r.levelno >= logging.INFO]
        assert 1 <= len(lines) <= 4, [r.getMessage() for r in lines]
        assert "down" in lines[0].getMessage()
        assert all("still down" in r.getMessage() for r in lines[1:])
        assert m.health.restarts <= 60 / 5.0 + 5  # one attempt per back-off step, not per tick
        caplog.clear()
        iface["up"] = True
        back = clock["t"]
        while not (m.health.up and any("back" in r.getMessage() for r in caplog.records)):
            clock["t"] += 0.1
            m.service(clock["t"])
            m.poll()
            m.send("SUP_Status", status)
            assert clock["t"] - back <= 5.0 + 0.2, "not back within one back-off step"
        after = [r.getMessage() for r in caplog.records if r.levelno >= logging.INFO]
        assert len(after) <= 2 and "back after" in after[-1], after  # (a reminder, then) back
    finally:
        m.shutdown()
        for b in FlakyBus.instances:
            b.shutdown()


def test_a_down_socketcan_interface_is_not_opened(tmp_path: Any) -> None:
    """A socket would bind to a down interface; open_bus reads IFF_UP first."""
    from supervisor.errors import BusError
    from supervisor.io.bus import link_is_up, open_bus

    (tmp_path / "can7").mkdir()
    (tmp_path / "can7" / "flags").write_text("0x80\n")  # IFF_NOARP, not IFF_UP
    assert link_is_up("can7", tmp_path) is False
    assert link_is_up("nope0", tmp_path) is None
    with pytest.raises(BusError, match=r"can7.*the interface is down"):
        open_bus(BusConfig("socketcan", "can7"), sys_net=tmp_path)
    (tmp_path / "can7" / "flags").write_text("0xc1\n")
    assert link_is_up("can7", tmp_path) is True
