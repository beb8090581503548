"""The bench bus backend: python-can's bus interface, by reference, never blocking."""

from __future__ import annotations

import can
import pytest

from hil.benchbus import BenchBus
from supervisor.lifecycle import open_resources


def test_frames_reach_every_other_endpoint_in_order() -> None:
    a, b, c = BenchBus("t1"), BenchBus("t1"), BenchBus("t1")
    other = BenchBus("t2")
    try:
        m1 = can.Message(arbitration_id=0x10, data=b"\x01", is_extended_id=False)
        m2 = can.Message(arbitration_id=0x11, data=b"\x02", is_extended_id=False)
        a.send(m1)
        a.send(m2)
        assert a.recv(0.0) is None  # never its own
        assert [b.recv(0.0), b.recv(0.0), b.recv(0.0)] == [m1, m2, None]
        assert c.pending == 2 and c.recv(1.0) is m1  # by reference; recv never waits
        assert other.recv(0.0) is None
    finally:
        for bus in (a, b, c, other):
            bus.shutdown()


def test_filters_and_shutdown() -> None:
    a = BenchBus("t3")
    b = BenchBus("t3", can_filters=[{"can_id": 0x20, "can_mask": 0x7FF}])
    a.send(can.Message(arbitration_id=0x21, is_extended_id=False))
    a.send(can.Message(arbitration_id=0x20, is_extended_id=False))
    got = b.recv(0.0)  # the filtered-out frame does not end a non-blocking read
    if got is None or got.arbitration_id != 0x20:
        a.shutdown()
        b.shutdown()
        pytest.fail(f"expected frame 0x20, got {got}")
    assert any("t3" in r for r in open_resources())
    b.shutdown()
    b.shutdown()  # idempotent
    a.send(can.Message(arbitration_id=0x20, is_extended_id=False))  # nobody listening: fine
    a.shutdown()
    assert not any("t3" in r for r in open_resources())
    with pytest.raises(can.CanOperationError):
        a.send(can.Message(arbitration_id=0x20, is_extended_id=False))
    assert "t3" not in BenchBus._channels


@pytest.mark.parametrize("filters", [
    [{"can_id": 0x100, "can_mask": 0x7FF, "extended": False},
     {"can_id": 0x210, "can_mask": 0x7FF, "extended": False}],  # the bench's: an id set
    [{"can_id": 0x100, "can_mask": 0x7FF}],  # extended frames pass too: python-can's loop
    [{"can_id": 0x100, "can_mask": 0x700, "extended": False}],
])
def test_filters_pass_the_frames_python_can_passes(filters: can.typechecking.CanFilters
                                                   ) -> None:
    """Whether kept as an id set or not, the filters pass what ``BusABC._matches_filters``
    passes: standard and extended frames, ids that match only in their low 11 bits."""
    a, b = BenchBus("t4"), BenchBus("t4", can_filters=filters)
    try:
        frames = [can.Message(arbitration_id=i, data=b"\x01", is_extended_id=ext)
                  for i in (0x100, 0x101, 0x1FF, 0x210, 0x900, 0x10100, 0x10210)
                  for ext in (False, True) if ext or i < 0x800]
        assert (b._accept is not None) == (filters[0] == {"can_id": 0x100, "can_mask": 0x7FF,
                                                          "extended": False})
        expected = [m for m in frames if b._matches_filters(m)]
        for m in frames:
            a.send(m)
        got = []
        while (m := b.recv(0.0)) is not None:
            got.append(m)
        assert got == expected and got
    finally:
        a.shutdown()
        b.shutdown()
