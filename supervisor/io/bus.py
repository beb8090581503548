"""Opening a python-can bus from configuration.

Backends of one bus interface, as python-can has them: ``socketcan`` (the default, ``can0``
on the Pi), ``virtual`` (in-process, the default in tests and on the bench), ``slcan``
(USB-serial adapters such as a CANable, through pyserial), or any other python-can interface
by name. Kernel receive filters for the contract's ids are installed where the backend has
them (SocketCAN). Other backends get no filters: python-can would only apply them in
software, where a foreign id costs the same as a rejected one, and a filtered frame makes a
non-blocking ``recv(0)`` return None early (which would end a lock-step drain too soon).
Foreign ids are then counted as ``unknown_id``.

A SocketCAN socket binds to an interface that is down without complaint (and then every send
fails with ``ENETDOWN``), so :func:`open_bus` checks the interface's ``IFF_UP`` flag first and
refuses to open a down interface: the IO manager's back-off then applies to it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from supervisor.errors import BusError

KNOWN_INTERFACES = ("socketcan", "virtual", "slcan")
IFF_UP = 0x1
SYS_NET = Path("/sys/class/net")


@dataclass(frozen=True, slots=True)
class BusConfig:
    """How to reach the CAN bus.

    ``bitrate`` is applied where the backend sets it (slcan); SocketCAN's bitrate is set by
    the system (systemd-networkd), and the supervisor only reports it. ``options`` pass
    through to ``can.Bus`` for any other interface.
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 500_000
    tx_timeout_s: float = 0.005
    kernel_filters: bool = True
    options: dict[str, Any] = field(default_factory=dict)


def _filters(frame_ids: Iterable[int]) -> list[dict[str, Any]]:
    """Exact-match 11-bit filters, merged into masks where ids share a block."""
    ids = sorted(set(frame_ids))
    filters: list[dict[str, Any]] = []
    i = 0
    while i < len(ids):
        # Merge aligned blocks of 16 consecutive ids (the peer frames) into one mask.
        base = ids[i] & ~0xF
        block = [x for x in ids[i:i + 16] if x & ~0xF == base]
        if len(block) == 16:
            filters.append({"can_id": base, "can_mask": 0x7F0, "extended": False})
            i += 16
        else:
            filters.append({"can_id": ids[i], "can_mask": 0x7FF, "extended": False})
            i += 1
    return filters


def link_is_up(channel: str, sys_net: Path = SYS_NET) -> bool | None:
    """Whether network interface ``channel`` is administratively up (``IFF_UP`` in
    ``/sys/class/net/<channel>/flags``); None when that cannot be read (no such interface,
    no sysfs): the caller then lets the socket say what is wrong."""
    try:
        flags = int((sys_net / channel / "flags").read_text().strip(), 16)
    except (OSError, ValueError):
        return None
    return bool(flags & IFF_UP)


def open_bus(config: BusConfig, frame_ids: Iterable[int] | None = None, *,
             sys_net: Path = SYS_NET) -> can.BusABC:
    """Open the bus described by ``config``, filtered to ``frame_ids`` if given.

    Raises ``BusError`` (an ``OSError``) with the interface and channel in the message, also
    for a SocketCAN interface that exists but is down.
    """
    if config.interface == "socketcan" and link_is_up(config.channel, sys_net) is False:
        raise BusError(f"cannot open CAN interface 'socketcan' channel {config.channel!r}: "
                       f"the interface is down (ip link set {config.channel} up, or "
                       "systemd-networkd: deploy/network/80-can0.network)")
    kwargs: dict[str, Any] = dict(config.options)
    if frame_ids is not None and config.kernel_filters and config.interface == "socketcan":
        kwargs["can_filters"] = _filters(frame_ids)
    if config.interface == "slcan":
        kwargs.setdefault("bitrate", config.bitrate)
    if config.interface == "virtual":
        kwargs.setdefault("receive_own_messages", False)
    try:
        return can.Bus(interface=config.interface, channel=config.channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise BusError(
            f"cannot open CAN interface {config.interface!r} channel {config.channel!r}: "
            f"{_open_error_text(exc, config.channel)}"
        ) from exc


def _open_error_text(exc: BaseException, channel: str) -> str:
    """Why the bus did not open; a permission error (a serial adapter's device node is
    root:dialout) says which group it needs and the command to run with sudo."""
    from supervisor.privilege import denied_cause, needs_root, running_as_root

    denied = denied_cause(exc)
    if denied is None or running_as_root():
        return str(exc)
    device = denied.filename or channel.split("@", 1)[0]
    return (f"permission denied opening {device}: "
            f"{needs_root(device if str(device).startswith('/') else None)}")
