"""``supervisor run`` as the real service process: starts, survives SIGHUP, stops on SIGTERM."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

SUPERVISOR = Path(sys.executable).with_name("supervisor")
DATA = Path(__file__).resolve().parents[1] / "supervisor" / "data"

CONFIG = """
[aircraft]
name = "2"
id = 1
home = [45.27, 27.96, 300.0]

[can]
interface = "virtual"
channel = "cli-run-{tag}"

[formation]
file = "v_3.json"

[timeouts]
ready_grace_s = 0.5
"""


@pytest.fixture
def config(tmp_path: Path) -> Path:
    shutil.copy(DATA / "formations" / "v_3.json", tmp_path / "v_3.json")
    p = tmp_path / "supervisor.toml"
    p.write_text(CONFIG.format(tag=os.getpid()))
    return p


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(0.2)
    yield s, path
    s.close()


def _start(config: Path, notify_path: str) -> subprocess.Popen[str]:
    env = dict(os.environ, NOTIFY_SOCKET=notify_path)
    env.pop("WATCHDOG_USEC", None)
    env.pop("WATCHDOG_PID", None)
    return subprocess.Popen([str(SUPERVISOR), "run", "--config", str(config)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_ready(sock: socket.socket, proc: subprocess.Popen[str], timeout: float) -> list[str]:
    """Datagrams up to and including READY=1 (fails if the process dies first)."""
    got: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        try:
            got.append(sock.recv(4096).decode())
        except TimeoutError:
            continue
        if "READY=1" in got[-1]:
            return got
    pytest.fail(f"no READY=1 within {timeout} s; got {got}")


def _stop(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    if proc.poll() is not None:
        out, err = proc.communicate()
        return proc.returncode, out, err
    proc.send_signal(signal.SIGTERM)
    try:
        out, err = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"did not stop on SIGTERM: {err}")
    return proc.returncode, out, err


def test_run_starts_degraded_and_stops_cleanly_on_sigterm(
        config: Path, notify_socket: tuple[socket.socket, str]) -> None:
    sock, path = notify_socket
    proc = _start(config, path)
    try:
        msgs = _wait_ready(sock, proc, timeout=20.0)
        # no autopilot on the bus: READY after the grace period, saying why it is degraded
        assert any("degraded" in m for m in msgs), msgs
        time.sleep(1.0)
        assert proc.poll() is None
    finally:
        rc, out, err = _stop(proc)
    assert rc == 0, err
    assert "Traceback" not in err and "Traceback" not in out
    assert "rejected frames: none" in err, err  # the per-kind summary at exit


def test_the_rejected_frames_summary_names_each_kind() -> None:
    from supervisor.cli.cmd_run import rejected_summary

    line = rejected_summary({"rx_frames": 900, "rx_bad_crc": 3, "rx_bad_unknown_id": 40,
                             "rx_bad_total": 43, "rx_bad_counter": 0},
                            {"peer_position_jump": 5})
    assert line == "rejected frames: 48 (unknown_id 40, peer_position_jump 5, crc 3)"
    line = rejected_summary({"rx_bad_error_frame": 12, "rx_error_bus_error": 11,
                             "rx_error_bus_off": 1, "rx_error_no_ack": 0}, {})
    assert line == ("rejected frames: 12 (error_frame 12); error frames by class: "
                    "bus_error 11, bus_off 1")


def test_sighup_reloads_rules_and_does_not_kill_it(
        config: Path, notify_socket: tuple[socket.socket, str]) -> None:
    sock, path = notify_socket
    proc = _start(config, path)
    try:
        _wait_ready(sock, proc, timeout=20.0)
        proc.send_signal(signal.SIGHUP)
        time.sleep(1.0)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        assert proc.poll() is None, proc.communicate()
    finally:
        rc, _out, err = _stop(proc)
    assert rc == 0, err
    assert "rules reloaded" in err, err
    assert "Traceback" not in err


def test_run_refuses_a_broken_config(tmp_path: Path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text('[aircraft]\nname = "x"\nid = 40\n[can]\ninterface = "virtual"\n')
    r = subprocess.run([str(SUPERVISOR), "run", "--config", str(p)], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2
    assert "aircraft.id" in r.stderr and "Traceback" not in r.stderr


def test_a_refused_start_is_an_error_in_the_journal(tmp_path: Path) -> None:
    """Issue 11: under systemd the lines naming the bad file and key are priority err
    (<3>), so 'journalctl -p warning' shows why the start failed, not only that it did."""
    p = tmp_path / "broken.toml"
    p.write_text('[aircraft]\nname = "x"\nid = 40\n[can]\ninterface = "virtual"\n')
    env = dict(os.environ, INVOCATION_ID="0123456789abcdef", JOURNAL_STREAM="8:1234")
    for cmd in ("run", "check"):
        r = subprocess.run([str(SUPERVISOR), cmd, "--config", str(p)], capture_output=True,
                           text=True, timeout=30, env=env)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.splitlines()
        named = [x for x in lines if "aircraft.id" in x]
        assert named and all(x.startswith("<3>") for x in named), r.stderr
        assert str(p) in named[0]
