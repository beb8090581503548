"""The ground link's connection: opened, read and written without ever blocking the tick.

pymavlink's ``mavutil`` does the protocol (MAVLink 2, the ``common`` dialect) and the
transport: UDP sockets are non-blocking in pymavlink already, the serial port is opened with
a zero read timeout and set here to a zero write timeout, so a full radio buffer drops a
message (counted) instead of stalling the loop. Each :meth:`GcsLink.poll` reads at most
``max_messages_per_tick`` messages; the rest wait in the socket for the next tick.

A link that cannot be opened, or fails while in use (a radio unplugged), is a counted fault
(``link_faults``) logged as one outage by :class:`supervisor.io.reconnect.Reconnect` and
reopened with exponential back-off. Signing: with a key, every outgoing message is signed
and every incoming one is parsed with its signature checked (``msg._signed``); which
messages *need* a signature is the station's decision, not the link's.
"""

from __future__ import annotations

import logging
import os
from collections import Counter
from collections.abc import Callable
from typing import Any

from supervisor.errors import GroundLinkError
from supervisor.gcs.settings import GcsSettings, pymavlink_device
from supervisor.io.reconnect import Reconnect

# MAVLink 2 (signing needs it): pymavlink picks the wire version from the environment when a
# dialect is set, which ``mavlink_connection(dialect=...)`` does on every open.
os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

log = logging.getLogger("supervisor.gcs")

DIALECT = "common"
#: What opens a connection: ``mavutil.mavlink_connection`` (tests may pass another).
Connect = Callable[..., Any]


def _accept_for_parsing(_mav: object, _msg_id: int) -> bool:
    """Let pymavlink hand over unsigned and badly signed messages too (marked
    ``_signed = False``), so that a refused command can be answered and counted instead of
    vanishing inside the parser as ``BAD_DATA``."""
    return True


class GcsLink:
    """One MAVLink connection to the ground (``settings.url``), reopened with back-off."""

    def __init__(self, settings: GcsSettings, *, key: bytes | None = None,
                 connect: Connect | None = None) -> None:
        self.settings = settings
        self.key = key
        self._connect = connect or mavutil.mavlink_connection
        self.reconnect = Reconnect(settings.url, log, backoff_min=settings.backoff_min_s,
                                   backoff_max=settings.backoff_max_s, label="ground link")
        self.counters: Counter[str] = Counter()
        self._conn: Any = None
        self._tried = False

    @property
    def up(self) -> bool:
        """Whether the connection is open."""
        return self._conn is not None

    @property
    def mav(self) -> Any:
        """The open connection's ``MAVLink`` object (its signing counters), or None."""
        return self._conn.mav if self._conn is not None else None

    def _open(self, now: float) -> None:
        s = self.settings
        device, baud = pymavlink_device(s.url)
        self.reconnect.attempted()
        try:
            conn = self._connect(device, baud=baud, source_system=s.system_id,
                                 source_component=s.component_id, dialect=DIALECT,
                                 autoreconnect=False)
            port = getattr(conn, "port", None)
            if port is not None and hasattr(port, "write_timeout"):
                port.write_timeout = 0  # a serial port: never wait for the radio
        except Exception as exc:  # pymavlink and pyserial raise OSError and others
            self._fail(now, f"cannot open: {exc}")
            return
        if self.key is not None:
            conn.setup_signing(self.key, sign_outgoing=True,
                               allow_unsigned_callback=_accept_for_parsing)
        self._conn = conn
        if not s.url.startswith("serial:"):
            self.reconnect.worked(now)  # a UDP socket that opened works

    def _fail(self, now: float, reason: str) -> None:
        self.counters["link_faults"] += 1
        if self._conn is not None:
            try:
                self._conn.close()
            except Exception as exc:  # closing a dead port may fail too; it is gone anyway
                log.debug("closing the ground link: %s", exc)
            self._conn = None
        self.reconnect.lost(now, reason)

    def poll(self, now: float) -> list[Any]:
        """Open or reopen the link when due, then read at most ``max_messages_per_tick``
        messages (pymavlink message objects, ``BAD_DATA`` left out and counted)."""
        if self._conn is None:
            if self._tried and not self.reconnect.due(now):
                return []
            self._tried = True
            self._open(now)
            if self._conn is None:
                return []
        out: list[Any] = []
        idle = 0
        for _ in range(self.settings.max_messages_per_tick):
            try:
                msg = self._conn.recv_msg()
            except OSError as exc:  # the radio went away (pyserial raises OSError kinds)
                self._fail(now, f"receive failed: {exc}")
                break
            except Exception as exc:  # hostile bytes that pymavlink chokes on: not fatal
                self.counters["parse_errors"] += 1
                log.debug("ground link: unparsable input: %s", exc)
                continue
            if msg is None:
                # nothing, or (UDP) a datagram without a whole message: once more, so a
                # cut-off datagram does not hold back the ones behind it until next tick
                idle += 1
                if idle >= 2:
                    break
                continue
            idle = 0
            if msg.get_type() == "BAD_DATA":
                self.counters["bad_data"] += 1
                continue
            self.counters["rx"] += 1
            out.append(msg)
        if out:
            self.reconnect.worked(now)
        return out

    def send(self, msg: Any, now: float) -> bool:
        """Send one pymavlink message without blocking; False when it could not go (link
        down, radio buffer full: counted as ``tx_dropped``; a failed port: an outage)."""
        if self._conn is None:
            self.counters["tx_dropped"] += 1
            return False
        try:
            self._conn.mav.send(msg)
        except TimeoutError:
            self.counters["tx_dropped"] += 1
            return False
        except OSError as exc:
            if type(exc).__name__ == "SerialTimeoutException":  # pyserial: buffer full
                self.counters["tx_dropped"] += 1
                return False
            self._fail(now, f"send failed: {exc}")
            return False
        except Exception as exc:  # a message pymavlink cannot pack is a bug here, not a fault
            self.counters["tx_errors"] += 1
            log.error("ground link: cannot send %s: %s", msg.get_type(), exc)
            return False
        self.counters["tx"] += 1
        if self.reconnect.in_outage:
            self.reconnect.worked(now)
        return True

    def close(self) -> None:
        """Close the connection (the process is stopping); a port that fails to close is
        logged, not raised: it is being let go of anyway."""
        if self._conn is not None:
            try:
                self._conn.close()
            except Exception as exc:
                log.warning("%s", GroundLinkError(f"closing ground link {self.settings.url}: "
                                                  f"{exc}"))
            finally:
                self._conn = None
