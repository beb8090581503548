"""deploy/network: every can0 gets a .network file whose [CAN] settings its driver accepts.

systemd-networkd applies the first ``.network`` file, in lexical order, whose ``[Match]``
matches the link (``Name=`` and ``Driver=`` globs; a link without a driver never matches a
``Driver=``). The kernel refuses a non-zero ``restart-ms`` (``RestartSec=``) on drivers that
cannot restart from bus-off, and networkd then leaves the link down
(``supervisor.io.candrivers``). ``tests/vcan/test_network_files_kernel.py`` asks a real
kernel (slcan under UML).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from networkd_match import NETWORK, chosen, restart_ms, sections

from supervisor.io import candrivers

DRIVERS = [*sorted(candrivers.RESTARTS), "gs_usb", "", "some_future_driver"]  # "": slcan


def kernel_refuses(can: dict[str, str], driver: str) -> str | None:
    """What the kernel says to these [CAN] settings on ``driver`` (None: accepted)."""
    if restart_ms(can) and candrivers.can_restart(driver) is not True:
        return "Device doesn't support restart from Bus Off"
    return None


@pytest.mark.parametrize("driver", DRIVERS)
def test_every_can0_gets_settings_its_driver_accepts(driver: str) -> None:
    path = chosen("can0", driver)
    assert path is not None, f"no .network file for can0 on {driver}"
    can = sections(path)["CAN"]
    assert can.get("BitRate") == "500K", path.name
    assert kernel_refuses(can, driver) is None, f"{path.name} on {driver}"


@pytest.mark.parametrize("driver", candrivers.SHIPPED_RESTART_MATCH)
def test_the_hats_restart_after_bus_off(driver: str) -> None:
    assert candrivers.can_restart(driver) is True
    path = chosen("can0", driver)
    assert path is not None and path.name == "79-can0-restart.network"
    assert restart_ms(sections(path)["CAN"]) == 100


def test_every_file_has_the_same_bitrate_and_is_not_required_for_online() -> None:
    files = sorted(NETWORK.glob("*.network"))
    assert len(files) == 2
    for path in files:
        s = sections(path)
        assert s["Link"]["RequiredForOnline"] == "no" and s["CAN"]["BitRate"] == "500K"


def test_a_restart_for_every_driver_is_caught(tmp_path: Path) -> None:
    """The shape of the old shipped file: RestartSec= for any can0."""
    (tmp_path / "80-can0.network").write_text("[Match]\nName=can0\n[CAN]\nBitRate=500K\n"
                                              "RestartSec=100ms\n")
    path = chosen("can0", "", tmp_path)
    assert path is not None
    assert kernel_refuses(sections(path)["CAN"], "") is not None
    assert kernel_refuses(sections(path)["CAN"], "gs_usb") is not None


def test_link_driver_reads_sysfs(tmp_path: Path) -> None:
    drv = tmp_path / "bus" / "spi" / "drivers" / "mcp251x"
    drv.mkdir(parents=True)
    dev = tmp_path / "net" / "can0" / "device"
    dev.mkdir(parents=True)
    (dev / "driver").symlink_to(drv)
    (tmp_path / "net" / "slcan0").mkdir()
    assert candrivers.link_driver("can0", tmp_path / "net") == "mcp251x"
    assert candrivers.link_driver("slcan0", tmp_path / "net") == ""
    assert candrivers.link_driver("nope0", tmp_path / "net") is None
