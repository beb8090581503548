"""The shipped .network files against a real kernel CAN driver (issue 11, item 1).

An ``slcan`` interface (the kernel's serial-line CAN driver, attached to a pseudo-terminal)
is a driver that cannot restart from bus-off. The settings networkd would apply to it from
``deploy/network`` (``tests/networkd_match.py``) are given to the kernel with ``ip link``:
they must be accepted and the link must come up. The HAT file's ``RestartSec=`` must be
refused, as ``supervisor.io.candrivers`` says, and the old shipped 80-can0.network would
have been. Needs root and the slcan module (the UML guest of tools/uml/run-in-uml.sh loads
it); skipped elsewhere.
"""

from __future__ import annotations

import fcntl
import os
import select
import struct
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from networkd_match import NETWORK, chosen, restart_ms, sections
from vcan_tools import tool

from supervisor.io import candrivers

pytestmark = pytest.mark.vcan

N_SLCAN = 17
TIOCSETD = 0x5423
TIOCSPTLCK = 0x40045431
TIOCGPTPEER = 0x5441
SYS_NET = Path("/sys/class/net")


def _adapter(master: int, stop: threading.Event, heard: list[bytes]) -> None:
    """The 'USB adapter' end of the line: reads what the driver sends (the driver waits for
    its commands to be written before it opens the link)."""
    while not stop.is_set():
        if select.select([master], [], [], 0.1)[0]:
            try:
                heard.append(os.read(master, 256))
            except OSError:
                return


@pytest.fixture
def slcan() -> Iterator[str]:
    """A new slcan interface on a pseudo-terminal; its name."""
    if os.geteuid() != 0 or not Path("/sys/module/slcan").exists():
        pytest.skip("needs root and the slcan module (run under tools/uml/run-in-uml.sh)")
    pts = tempfile.mkdtemp(prefix="pts-", dir="/run" if Path("/run").is_dir() else None)
    subprocess.run(["mount", "-t", "devpts", "-o", "newinstance,ptmxmode=0666", "devpts", pts],
                   check=True, timeout=20)
    before = set(os.listdir(SYS_NET))
    master = os.open(f"{pts}/ptmx", os.O_RDWR | os.O_NOCTTY)
    slave = -1
    stop = threading.Event()
    heard: list[bytes] = []
    reader = threading.Thread(target=_adapter, args=(master, stop, heard), daemon=True)
    reader.start()
    try:
        fcntl.ioctl(master, TIOCSPTLCK, struct.pack("i", 0))
        slave = fcntl.ioctl(master, TIOCGPTPEER, os.O_RDWR | os.O_NOCTTY)
        fcntl.ioctl(slave, TIOCSETD, struct.pack("i", N_SLCAN))
        deadline = time.monotonic() + 20
        while not (new := set(os.listdir(SYS_NET)) - before):
            assert time.monotonic() < deadline, "no slcan interface appeared"
            time.sleep(0.05)
        yield new.pop()
    finally:
        stop.set()
        reader.join(timeout=5)
        if slave >= 0:
            os.close(slave)
        os.close(master)
        subprocess.run(["umount", pts], check=False, timeout=20)
        os.rmdir(pts)


def ip_can(ifname: str, can: dict[str, str]) -> subprocess.CompletedProcess[str]:
    """``ip link set IF type can`` with what networkd would send for these [CAN] settings."""
    args = [tool("ip"), "link", "set", ifname, "type", "can"]
    if "BitRate" in can:
        args += ["bitrate", str(int(can["BitRate"].rstrip("K")) * 1000)]
    if "RestartSec" in can:
        args += ["restart-ms", str(restart_ms(can))]
    return subprocess.run(args, capture_output=True, text=True, timeout=20, check=False)


def test_slcan_takes_the_shipped_settings_and_comes_up(slcan: str) -> None:
    driver = candrivers.link_driver(slcan)
    assert driver == "" and candrivers.can_restart(driver) is False
    path = chosen("can0", driver)
    assert path is not None and path.name == "80-can0.network"
    proc = ip_can(slcan, sections(path)["CAN"])
    assert proc.returncode == 0, proc.stderr
    up = subprocess.run([tool("ip"), "link", "set", slcan, "up"], capture_output=True,
                        text=True, timeout=20, check=False)
    assert up.returncode == 0, up.stderr
    assert int((SYS_NET / slcan / "flags").read_text(), 16) & 0x1


def test_slcan_refuses_restart_after_bus_off(slcan: str) -> None:
    """What the HAT file (and the old shipped 80-can0.network) would do to an slcan can0."""
    proc = ip_can(slcan, sections(NETWORK / "79-can0-restart.network")["CAN"])
    assert proc.returncode != 0
    assert "Device doesn't support restart from Bus Off" in proc.stderr
