"""Helpers for the vcan tests: can-utils wrappers, a candump reader and its line parser.

These tests run only where SocketCAN with vcan interfaces exists (see tests/vcan_plugin.py,
which runs them under User-Mode Linux elsewhere), so a missing interface or tool here is a
test failure, not a skip: CI installs can-utils and the runner creates vcan0..vcan3.
"""

from __future__ import annotations

import queue
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import can
import cantools
import pytest
from cantools.database.can import Database

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "can_dbc" / "uav_formation.dbc"
PROBE_ID = 0x7FF
_LOG_LINE = re.compile(r"^\((\d+\.\d+)\)\s+(\S+)\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)$")


@dataclass(frozen=True)
class Frame:
    """One frame as candump -L logged it."""

    channel: str
    arbitration_id: int
    data: bytes
    line: str


def load_db() -> Database:
    """The project DBC, loaded with cantools."""
    db = cantools.database.load_file(str(DBC))
    assert isinstance(db, Database)
    return db


def parse_candump_line(line: str) -> Frame | None:
    """Parse one ``candump -L`` line (``(ts) vcan0 123#AABB``); None for anything else."""
    m = _LOG_LINE.match(line.strip())
    if m is None:
        return None
    return Frame(m.group(2), int(m.group(3), 16), bytes.fromhex(m.group(4)), line.strip())


def tool(name: str) -> str:
    """Path of a can-utils program; fails the test if it is not installed."""
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"'{name}' not found: install can-utils", pytrace=False)
    return path


def require_interface(name: str) -> str:
    """``name`` if that network interface exists; fails the test otherwise."""
    if not Path("/sys/class/net", name).exists():
        pytest.fail(f"SocketCAN interface {name} missing (tools/uml/run-in-uml.sh creates "
                    "vcan0..vcan3)", pytrace=False)
    return name


class CanDump:
    """``candump -L`` as a subprocess, its lines read by a thread into a queue.

    ``wait_ready`` sends probe frames (id 0x7FF) until candump shows one, so frames sent after
    it are certainly seen: no sleeping and hoping the subprocess has bound its socket.
    """

    def __init__(self, channel: str, *filters: str) -> None:
        # With filters, let the probe frame through too (see wait_ready).
        spec = channel + ("," + ",".join([*filters, f"{PROBE_ID:03X}:7FF"]) if filters else "")
        self.channel = channel
        self.proc = subprocess.Popen([tool("candump"), "-L", spec], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1)
        self.lines: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def wait_ready(self, timeout: float = 20.0) -> None:
        """Send probe frames on the channel until candump logs one."""
        deadline = time.monotonic() + timeout
        with can.Bus(interface="socketcan", channel=self.channel) as bus:
            while time.monotonic() < deadline:
                bus.send(can.Message(arbitration_id=PROBE_ID, data=b"\xee",
                                     is_extended_id=False))
                try:
                    while True:
                        frame = parse_candump_line(self.lines.get(timeout=0.2))
                        if frame is not None and frame.arbitration_id == PROBE_ID:
                            self._drain()
                            return
                except queue.Empty:
                    continue
        raise AssertionError(f"candump on {self.channel} showed no probe frame in {timeout}s")

    def _drain(self) -> None:
        time.sleep(0.05)
        while True:
            try:
                self.lines.get_nowait()
            except queue.Empty:
                return

    def frames(self, n: int, timeout: float = 20.0,
               keep: Callable[[Frame], bool] = lambda f: f.arbitration_id != PROBE_ID,
               ) -> list[Frame]:
        """The next ``n`` logged frames that ``keep`` accepts (fails after ``timeout``)."""
        out: list[Frame] = []
        deadline = time.monotonic() + timeout
        while len(out) < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"candump saw {len(out)} of {n} frames in {timeout}s: "
                                     f"{[f.line for f in out]}")
            try:
                frame = parse_candump_line(self.lines.get(timeout=left))
            except queue.Empty:
                continue
            if frame is not None and keep(frame):
                out.append(frame)
        return out

    def close(self) -> None:
        """Stop candump and its reader (idempotent)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._reader.join(timeout=5)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()
