"""The sd_notify client: real datagrams to a socket the test owns, rate-limited pings, errors."""

from __future__ import annotations

import itertools
import logging
import os
import socket
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from supervisor.notify import ServiceNotifier, socket_address


@pytest.fixture
def listener(tmp_path: Path) -> Iterator[tuple[str, socket.socket]]:
    path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield path, sock
    sock.close()


def test_socket_address_forms() -> None:
    assert socket_address("/run/systemd/notify") == "/run/systemd/notify"
    assert socket_address("@abc") == b"\0abc"
    with pytest.raises(ValueError):
        socket_address("relative/path")
    with pytest.raises(ValueError):
        socket_address("")


def test_messages_reach_the_socket(listener: tuple[str, socket.socket]) -> None:
    path, sock = listener
    with ServiceNotifier.from_env({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "3000000"}) as n:
        assert n.enabled and n.watchdog_interval_s == pytest.approx(1.0)
        assert n.ready("maintain mode,\nmodule formation")
        assert sock.recv(4096) == b"READY=1\nSTATUS=maintain mode, module formation"
        assert n.status("synchronization / formation")
        assert sock.recv(4096) == b"STATUS=synchronization / formation"
        assert n.watchdog(10.0)
        assert sock.recv(4096) == b"WATCHDOG=1"
        assert n.stopping("released control")
        assert sock.recv(4096) == b"STOPPING=1\nSTATUS=released control"
        assert n.failures == 0


def test_abstract_socket() -> None:
    name = f"uav-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    sock.settimeout(2.0)
    try:
        with ServiceNotifier(f"@{name}") as n:
            assert n.ready("up")
            assert sock.recv(4096).startswith(b"READY=1\n")
    finally:
        sock.close()


def test_watchdog_rate_limited_on_the_time_passed_in() -> None:
    n = ServiceNotifier(None, watchdog_usec=300_000)  # no socket: records only
    assert n.watchdog_interval_s == pytest.approx(0.1)
    # a 50 Hz loop for 1 s: pings every 0.1 s, not every tick
    sent = [n.watchdog(k * 0.02) for k in range(50)]
    assert sum(sent) == 10
    assert sent[0] and sent[5] and not sent[1]
    assert list(n.sent).count("WATCHDOG=1") == 10
    assert n.pings == 10


def test_no_watchdog_no_pings() -> None:
    n = ServiceNotifier.from_env({})
    assert not n.enabled and n.watchdog_interval_s is None
    assert not n.watchdog(0.0) and not n.watchdog(100.0)
    assert n.ready("x")  # recorded, counts as success
    assert list(n.sent) == ["READY=1\nSTATUS=x"]


def test_status_unchanged_is_not_resent() -> None:
    n = ServiceNotifier()
    n.status("maintain")
    n.status("maintain")
    n.status("synchronization")
    assert list(n.sent) == ["STATUS=maintain", "STATUS=synchronization"]


def test_watchdog_pid_of_another_process_disables_watchdog() -> None:
    env = {"NOTIFY_SOCKET": "/nonexistent/sock", "WATCHDOG_USEC": "2000000"}
    other = ServiceNotifier.from_env({**env, "WATCHDOG_PID": "1"}, pid=4242)
    assert other.watchdog_interval_s is None
    other.close()
    mine = ServiceNotifier.from_env({**env, "WATCHDOG_PID": str(os.getpid())})
    assert mine.watchdog_interval_s == pytest.approx(2.0 / 3.0)
    mine.close()


def test_bad_watchdog_usec_is_logged_not_raised(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.ERROR):
        n = ServiceNotifier.from_env({"WATCHDOG_USEC": "soon"})
    assert n.watchdog_interval_s is None
    assert "WATCHDOG_USEC" in caplog.text


def test_send_failures_counted_logged_rate_limited(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    clock = [0.0]
    n = ServiceNotifier(str(tmp_path / "nobody-listens.sock"), watchdog_usec=30_000,
                        clock=lambda: clock[0])
    with caplog.at_level(logging.ERROR, logger="supervisor.notify"):
        for k in range(20):
            assert n.watchdog(k * 1.0) is False  # never raises
    assert n.failures == 20 and n.pings == 0
    lines = [r for r in caplog.records if "cannot notify systemd" in r.getMessage()]
    assert len(lines) == 1  # rate-limited: one line, not twenty
    clock[0] = 100.0
    with caplog.at_level(logging.ERROR, logger="supervisor.notify"):
        n.stopping("bye")
    assert "19 similar suppressed" in caplog.records[-1].getMessage()
    n.close()


def test_injected_sender_error() -> None:
    def broken(data: bytes) -> None:
        raise ConnectionRefusedError("refused")

    n = ServiceNotifier("/x", sender=broken)
    assert n.ready("x") is False
    assert n.failures == 1


def test_closed_notifier_records_only(listener: tuple[str, socket.socket]) -> None:
    path, _sock = listener
    n = ServiceNotifier(path)
    n.close()
    n.close()
    assert n.stopping("late") is False
    assert list(n.sent) == ["STOPPING=1\nSTATUS=late"]


# --- end to end: `supervisor run` under a fake service manager ---------------------------

REPO = Path(__file__).resolve().parents[1]


def _config(tmp_path: Path, channel: str) -> Path:
    cfg = tmp_path / "supervisor.toml"
    cfg.write_text(
        '[aircraft]\nname = "uav1"\nid = 1\nhome = [45.27, 27.96, 300.0]\n'
        f'[can]\ninterface = "virtual"\nchannel = "{channel}"\n'
        "[timeouts]\nready_grace_s = 0.5\n"
    )
    return cfg


def test_supervisor_run_notifies_ready_watchdog_stopping(
    listener: tuple[str, socket.socket], tmp_path: Path
) -> None:
    import signal
    import subprocess
    import sys
    import time

    path, sock = listener
    sock.settimeout(0.2)
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_PID", "JOURNAL_STREAM")}
    env.update(NOTIFY_SOCKET=path, WATCHDOG_USEC="2000000", INVOCATION_ID="test-invocation")
    exe = Path(sys.executable).with_name("supervisor")
    proc = subprocess.Popen(
        [str(exe), "run", "--config", str(_config(tmp_path, f"notify-{uuid.uuid4().hex[:8]}"))],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    messages: list[tuple[float, str]] = []
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                messages.append((time.monotonic(), sock.recv(4096).decode()))
            except TimeoutError:
                continue
            ready = any(m.startswith("READY=1") for _, m in messages)
            if ready and sum(m == "WATCHDOG=1" for _, m in messages) >= 4:
                break
        assert proc.poll() is None, f"supervisor run exited early:\n{proc.communicate()[1]}"
        proc.send_signal(signal.SIGTERM)
        end = time.monotonic() + 10
        while time.monotonic() < end:
            try:
                messages.append((time.monotonic(), sock.recv(4096).decode()))
            except TimeoutError:
                if proc.poll() is not None:
                    break
        code = proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    _, err = proc.communicate()
    texts = [m for _, m in messages]
    assert code == 0, err
    ready_msg = next(m for m in texts if m.startswith("READY=1"))
    assert "STATUS=" in ready_msg  # with the reason: here no telemetry within the grace period
    pings = [t for t, m in messages if m == "WATCHDOG=1"]
    assert len(pings) >= 4
    # systemd would kill the service if two pings were WATCHDOG_USEC (2 s) apart
    assert max(b - a for a, b in itertools.pairwise(pings)) < 2.0
    assert texts[-1].startswith("STOPPING=1\nSTATUS=")
    # under systemd (INVOCATION_ID set) the log lines carry syslog priorities
    assert any(line.startswith("<6>supervisor") for line in err.splitlines()), err


def test_stalled_control_loop_stops_the_pings() -> None:
    """The loop pings from its own thread: when a tick hangs, the pings stop."""
    import threading
    import time
    from types import SimpleNamespace

    from supervisor.loop import ControlLoop

    class FakeSupervisor:
        """Just enough of ``supervisor.app.Supervisor`` for the loop."""

        def __init__(self) -> None:
            self.io = SimpleNamespace(health=SimpleNamespace(up=True, last_error=None))
            self.state = SimpleNamespace(own=object())
            self.config = SimpleNamespace(rules_dir=None)
            self.ticks = 0
            self.released = 0

        def tick(self, now: float) -> None:
            self.ticks += 1

        def release(self) -> None:
            self.released += 1

        def status_text(self) -> str:
            return "active: mode maintain, module formation"

    wire: list[str] = []
    notifier = ServiceNotifier("/fake", watchdog_usec=60_000, sender=lambda b: wire.append(
        b.decode()))
    stall = threading.Event()
    stalled = threading.Event()
    resume = threading.Event()

    def before_tick(now: float) -> None:
        if stall.is_set():
            stalled.set()
            resume.wait(10)
            stall.clear()

    sup = FakeSupervisor()
    stop = threading.Event()
    loop = ControlLoop(sup, notifier, rate_hz=100.0,  # type: ignore[arg-type]
                       ready_grace_s=1.0, stop=stop, before_tick=before_tick)
    thread = threading.Thread(target=loop.run, daemon=True)
    thread.start()
    try:
        def wait_for(cond: Callable[[], bool], what: str) -> None:
            end = time.monotonic() + 10
            while not cond():
                assert time.monotonic() < end, what
                time.sleep(0.01)

        wait_for(lambda: notifier.pings >= 3 and notifier.is_ready, "loop never pinged")
        assert wire[0] == "WATCHDOG=1" and any(m.startswith("READY=1") for m in wire)
        stall.set()
        assert stalled.wait(10)
        before = notifier.pings
        time.sleep(0.3)  # fifteen ping intervals (20 ms) with the loop hung
        assert notifier.pings == before, "pings continued while the loop was stalled"
        resume.set()
        wait_for(lambda: notifier.pings > before, "pings did not resume after the stall")
    finally:
        resume.set()
        stop.set()
        thread.join(10)
    assert not thread.is_alive()
    assert sup.released >= 1
    assert wire[-1] == "STOPPING=1\nSTATUS=stopping: control released to the autopilot"
