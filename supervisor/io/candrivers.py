"""What the kernel's CAN drivers accept, for the deploy files and ``supervisor doctor``.

Automatic restart after bus-off (``restart-ms``, systemd-networkd's ``[CAN] RestartSec=``) is
done by the driver's ``do_set_mode`` callback. Since the fix "can: netlink: can_changelink():
fix NULL pointer deref of struct can_priv::do_set_mode" (mainline 6.16, in the stable series
down to 6.1: the UML kernel 6.1.176 of the tests has it) the kernel refuses a non-zero
``restart-ms`` on a driver without one: "Device doesn't support restart from Bus Off"
(EOPNOTSUPP), and systemd-networkd then fails the whole link, leaving it down. A zero or
absent ``restart-ms`` is accepted by every driver.

:data:`RESTARTS` lists drivers whose ``do_set_mode`` is in the kernel tree (the HATs the
deploy guide documents first); :data:`CANNOT_RESTART` those known to refuse (``slcan``:
tested under UML; ``gs_usb``: reported in issue 11). A driver in neither is unknown: the
shipped files leave ``RestartSec=`` unset for it, which is safe everywhere.
"""

from __future__ import annotations

from pathlib import Path

#: Drivers that restart from bus-off (``ethtool -i`` / udev ``ID_NET_DRIVER`` names).
RESTARTS = frozenset({
    "mcp251x", "mcp251xfd", "flexcan", "m_can", "m_can_platform", "tcan4x5x", "c_can",
    "c_can_platform", "sja1000", "sja1000_platform", "peak_usb", "kvaser_usb", "ems_usb",
    "esd_usb", "usb_8dev", "xilinx_can", "rcar_can", "rcar_canfd", "sun4i_can", "ti_hecc",
    "at91_can", "ctucanfd",
})

#: Drivers that refuse ``restart-ms`` (``""``: no device driver, as for ``slcan``).
CANNOT_RESTART = frozenset({"", "gs_usb", "slcan", "vcan", "vxcan"})

#: The drivers the shipped ``79-can0-restart.network`` matches (the deploy guide's HATs).
SHIPPED_RESTART_MATCH = ("mcp251x", "mcp251xfd")


def can_restart(driver: str | None) -> bool | None:
    """Whether ``driver`` restarts by itself after bus-off: True, False, or None (unknown,
    also for ``driver`` None: not known).

    ``""`` as the driver (no ``device/driver`` link in sysfs) is a line-discipline device
    such as ``slcan``, which cannot."""
    if driver is None:
        return None
    if driver in CANNOT_RESTART:
        return False
    if driver in RESTARTS:
        return True
    return None


def link_driver(channel: str, sys_net: Path = Path("/sys/class/net")) -> str | None:
    """The kernel driver of network interface ``channel`` (its ``device/driver`` link);
    ``""`` when it has none (virtual and line-discipline interfaces such as slcan), None
    when the interface is not in sysfs."""
    if not (sys_net / channel).exists():
        return None
    try:
        return (sys_net / channel / "device" / "driver").resolve(strict=True).name
    except OSError:
        return ""
