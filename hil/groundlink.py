"""The bench's ground link (``hil-bench fly --gcs URL [--gcs-key FILE]``), in both modes.

Every bench aircraft is its own MAVLink system (``aircraft id + 1``, as a supervisor's
``[gcs] system_id`` defaults to) on one ground-station URL. In-process the bench opens one
link per aircraft itself; in real time each ``supervisor run`` process opens its own, from the
``[gcs]`` section written into its config (:func:`gcs_section`). So the URL must be one that
several links can share: ``udpout:HOST:PORT`` (each link sends from its own source port, and
QGroundControl, MAVProxy or a pymavlink ``udpin`` listener on that port takes every system
and answers each one). ``udpin:`` cannot be shared: the links could all bind the port
(pymavlink sets SO_REUSEADDR) but the kernel gives what the ground sends to the last one
bound only, so the other aircraft would never hear a command; nor can one serial radio be
opened by several links. Both are refused with one line when there is more than one aircraft.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from supervisor.errors import ConfigError
from supervisor.gcs import keys
from supervisor.gcs.settings import check_url

URL_OPTION = "--gcs"
KEY_OPTION = "--gcs-key"


def system_id(aircraft_id: int) -> int:
    """The MAVLink system id of bench aircraft ``aircraft_id`` (MAVLink's 0 is "every
    system", so ids start at 1)."""
    return aircraft_id + 1


def check_gcs_url(url: str, aircraft: int) -> None:
    """Raise ``ConfigError`` (one line, naming ``--gcs``) unless ``url`` is a ground link
    that ``aircraft`` links (one per bench aircraft) can share."""
    problem = check_url(url)
    if problem is not None:
        raise ConfigError(problem, URL_OPTION)
    kind = url.partition(":")[0]
    if aircraft <= 1 or kind == "udpout":
        return
    if kind == "udpin":
        raise ConfigError(
            f"{url}: {aircraft} aircraft cannot share one listening port (only the last link "
            "bound would hear the ground station); give udpout:GCS_IP:PORT: the ground station "
            "listens (QGroundControl on UDP 14550, MAVProxy --master=udpin:0.0.0.0:14550) and "
            "takes every aircraft from its own source port", URL_OPTION)
    raise ConfigError(
        f"{url}: {aircraft} aircraft cannot share one serial radio; give udpout:GCS_IP:PORT "
        "(QGroundControl listens on UDP 14550)", URL_OPTION)


def load_gcs_key(path: Path) -> bytes:
    """The signing key in ``path``, checked as a supervisor checks its ``[gcs] key_file``
    (64 hex digits, mode 0600); raises ``ConfigError`` naming ``--gcs-key``."""
    return keys.load(path, KEY_OPTION)


def gcs_section(url: str, aircraft_id: int, key_file: Path | None = None) -> dict[str, Any]:
    """The ``[gcs]`` section of bench aircraft ``aircraft_id``'s supervisor config: the link
    on, to ``url``, its own system id, and the signing key file (absolute, so the config
    reads it wherever it is run from) when there is one; rates are the defaults, the
    in-process bench's."""
    section: dict[str, Any] = {"enabled": True, "url": url,
                               "system_id": system_id(aircraft_id)}
    if key_file is not None:
        section["key_file"] = str(key_file.resolve())
    return section
