"""The sd_notify client: real datagrams to a socket the test owns, rate-limited pings, errors."""

from __future__ import annotations

import logging
import os
import socket
import uuid
from collections.abc import Iterator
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
