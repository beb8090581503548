"""The ``[gcs]`` section's values, validated: where the ground link goes and how often each
message is sent.

No pymavlink here, so that ``supervisor check`` and the config parser need nothing but the
standard library to validate a ground link they will not open.
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass, field
from pathlib import Path

#: Default telemetry rates (Hz); 0 switches a message off. HEARTBEAT is 1 Hz by convention
#: (a GCS counts a vehicle lost after a few missed heartbeats).
DEFAULT_RATES: dict[str, float] = {
    "heartbeat": 1.0,
    "global_position_int": 4.0,
    "attitude": 4.0,
    "vfr_hud": 2.0,
    "sys_status": 1.0,
    "battery_status": 0.5,
}
#: Serial baud rates a telemetry radio (SiK, RFD900) is configured for.
SERIAL_BAUDS = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600)


@dataclass(frozen=True, slots=True)
class GcsSettings:
    """A validated ``[gcs]`` section. ``system_id`` is the MAVLink system id (default:
    ``aircraft.id + 1``, as MAVLink's 0 means "every system"); ``key_file`` holds the fleet's
    signing key (None: commands are accepted unsigned, with a warning at start)."""

    enabled: bool = False
    url: str = "udpout:127.0.0.1:14550"
    system_id: int = 1
    component_id: int = 1
    key_file: Path | None = None
    rates: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES))
    #: messages read per tick at most (the rest wait in the socket for the next tick)
    max_messages_per_tick: int = 32
    #: operator commands forwarded per tick at most (more are answered "temporarily
    #: rejected": a flood of commands does not reach the rules)
    max_commands_per_tick: int = 4
    #: STATUSTEXT messages per second at most (burst of twice that)
    statustext_per_s: float = 2.0
    backoff_min_s: float = 0.5
    backoff_max_s: float = 10.0
    #: the highest telemetry rate (``loop.rate_hz``: one message of a kind per tick)
    max_rate_hz: float = 10.0


def check_url(url: str) -> str | None:
    """What is wrong with a ground-link ``url`` (None when it is fine).

    ``udpout:IP:PORT`` sends to a ground station, ``udpin:IP:PORT`` listens for one,
    ``serial:DEVICE:BAUD`` is a telemetry radio. UDP hosts must be IP addresses: resolving a
    name could block the control loop.
    """
    kind, _, rest = url.partition(":")
    if kind in ("udpout", "udpin"):
        host, _, port = rest.rpartition(":")
        try:
            ipaddress.ip_address(host)
        except ValueError:
            return f"{host!r} is not an IP address (names are not resolved: it could block)"
        if not port.isdigit() or not 0 < int(port) < 65536:
            return f"port {port!r} is not in [1, 65535]"
        return None
    if kind == "serial":
        device, _, baud = rest.rpartition(":")
        if not device.startswith("/"):
            return f"serial device {device!r} must be an absolute path (/dev/ttyAMA0)"
        if not baud.isdigit() or int(baud) not in SERIAL_BAUDS:
            return f"baud {baud!r} is not one of {', '.join(map(str, SERIAL_BAUDS))}"
        return None
    return f"{url!r}: must be udpout:IP:PORT, udpin:IP:PORT or serial:DEVICE:BAUD"


def pymavlink_device(url: str) -> tuple[str, int]:
    """The device string and baud rate pymavlink's ``mavlink_connection`` takes for a
    checked ``url`` (``serial:/dev/ttyAMA0:57600`` -> ``("/dev/ttyAMA0", 57600)``)."""
    kind, _, rest = url.partition(":")
    if kind == "serial":
        device, _, baud = rest.rpartition(":")
        return device, int(baud)
    return url, 57600
