"""End-to-end protection of safety-relevant frames, in the manner of AUTOSAR E2E profile 1.

Byte 0 of a protected frame is a CRC-8 (SAE J1850: polynomial 0x1D, start 0xFF, final XOR
0xFF) over the 16-bit data id (the CAN id, low byte first) followed by bytes 1..7. The low
nibble of byte 1 is an alive counter 0..14 that the sender increments by one per frame
(modulo 15). A receiver rejects a frame whose CRC is wrong (corrupt, or meant for another
id), whose counter did not move (repeated or stale), or that jumped further than
``max_delta`` (frames lost: accepted, but the gap is counted). The counter value 15 is
never sent (profile 1 reserves it), so a stuck-at-ones sender is caught too.

A receiver that has heard nothing valid from its sender for longer than ``timeout_s``
forgets the stream and takes the next frame as a new one (``INITIAL``), as AUTOSAR E2E's
state machine does after its timeout: a sender that restarted begins again at counter 0, and
its first frames must not be rejected as a "wrong sequence" against the counter of the
process that died. Time is passed in with each frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

COUNTER_MODULO = 15


def _make_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _make_table()


def crc8_j1850(data: bytes | bytearray, start: int = 0xFF) -> int:
    """CRC-8 SAE J1850 of ``data`` (check value of b"123456789" is 0x4B)."""
    crc = start
    for byte in data:
        crc = _TABLE[crc ^ byte]
    return crc ^ 0xFF


def _id_crc(data_id: int) -> int:
    """The CRC register after the data id (low byte first): where every frame's CRC starts."""
    return _TABLE[_TABLE[0xFF ^ (data_id & 0xFF)] ^ ((data_id >> 8) & 0xFF)]


def frame_crc(data_id: int, payload: bytes | bytearray) -> int:
    """The CRC of an 8-byte protected frame: over the data id and bytes 1..7."""
    return _payload_crc(_id_crc(data_id), payload)


def _payload_crc(crc: int, payload: bytes | bytearray, t: tuple[int, ...] = _TABLE) -> int:
    if len(payload) == 8:  # every protected frame: unrolled, this runs for each one received
        return t[t[t[t[t[t[t[crc ^ payload[1]] ^ payload[2]] ^ payload[3]] ^ payload[4]]
                         ^ payload[5]] ^ payload[6]] ^ payload[7]] ^ 0xFF
    for byte in payload[1:]:
        crc = t[crc ^ byte]
    return crc ^ 0xFF


def protect(data_id: int, payload: bytearray, counter: int) -> None:
    """Write ``counter`` into the low nibble of byte 1 and the CRC into byte 0, in place."""
    payload[1] = (payload[1] & 0xF0) | (counter % COUNTER_MODULO)
    payload[0] = frame_crc(data_id, payload)


class Check(Enum):
    """Outcome of checking one received protected frame."""

    OK = "ok"
    OK_SOME_LOST = "ok_some_lost"
    INITIAL = "initial"
    CRC = "crc"
    REPEATED = "repeated"
    WRONG_SEQUENCE = "wrong_sequence"
    BAD_COUNTER = "bad_counter"


@dataclass(slots=True)
class E2EReceiver:
    """Receiver state for one protected data id.

    ``max_delta`` is the largest counter jump still accepted (frames lost in between). After a
    jump beyond it the receiver resynchronises on that frame but rejects it, as profile 1's
    "wrong sequence" does, so one stray frame cannot take over the stream.
    """

    data_id: int
    max_delta: int = 3
    timeout_s: float | None = None
    last_counter: int | None = None
    last_t: float | None = None
    _start: int = field(init=False, repr=False, default=0)

    def __post_init__(self) -> None:
        self._start = _id_crc(self.data_id)

    def check(self, payload: bytes | bytearray, now: float | None = None) -> Check:
        """Check one frame received at ``now`` (s; None: no timeout) and update the state."""
        if len(payload) < 2 or payload[0] != _payload_crc(self._start, payload):
            return Check.CRC
        counter = payload[1] & 0x0F
        if counter >= COUNTER_MODULO:
            return Check.BAD_COUNTER
        if now is not None:
            if (self.timeout_s is not None and self.last_t is not None
                    and now - self.last_t > self.timeout_s):
                self.last_counter = None  # the sender was silent: a new stream
            self.last_t = now
        last, self.last_counter = self.last_counter, counter
        if last is None:
            return Check.INITIAL
        delta = (counter - last) % COUNTER_MODULO
        if delta == 0:
            return Check.REPEATED
        if delta == 1:
            return Check.OK
        if delta <= self.max_delta:
            return Check.OK_SOME_LOST
        return Check.WRONG_SEQUENCE

    def reset(self) -> None:
        """Forget the stream (the next frame is accepted as initial)."""
        self.last_counter = None
        self.last_t = None
