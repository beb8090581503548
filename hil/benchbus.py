"""The bench's CAN bus: a python-can bus backend for lock-step runs in one process.

python-can's ``virtual`` interface is built for threads: every frame is deep-copied for each
receiver and goes through a locked queue, which on the bench costs more than the flight
dynamics. This backend is the same bus interface (``can.BusABC``: ``send``, ``recv``,
filters, ``shutdown``) for the one case the bench has: every endpoint lives in this process
and is drained by the same thread between steps. So a frame is delivered by reference (a
``can.Message`` is treated as immutable once sent: nobody on the bench mutates a received
frame) and ``recv`` never waits: in lock step, a frame that is not there yet will not arrive
while the caller blocks.

Channels are named like ``virtual`` channels; endpoints on the same channel see each
other's frames, never their own.
"""

from __future__ import annotations

import logging
from collections import deque
from typing import Any, ClassVar

import can

from supervisor import lifecycle

_LOG = logging.getLogger("can.bus")  # python-can's BusABC logs received frames here


class BenchBus(can.BusABC):
    """One endpoint on an in-process, single-threaded bench channel."""

    _channels: ClassVar[dict[str, list[BenchBus]]] = {}

    def __init__(self, channel: str, can_filters: can.typechecking.CanFilters | None = None,
                 **kwargs: Any) -> None:
        self._queue: deque[can.Message] = deque()
        self._accept: frozenset[int] | None = None  # see _apply_filters
        self._name = str(channel)
        self._peers = BenchBus._channels.setdefault(self._name, [])
        self._peers.append(self)
        self.channel_info = f"bench channel {channel}"
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)
        lifecycle.track(self, self.channel_info)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver ``msg`` to every other endpoint on the channel."""
        if self._is_shutdown:
            raise can.CanOperationError("the bench bus endpoint is shut down")
        for peer in self._peers:
            if peer is not self:
                peer._queue.append(msg)

    def _apply_filters(self, filters: can.typechecking.CanFilters | None) -> None:
        """Keep the filters as a set of ids when every one of them takes one standard id
        (``can_mask`` 0x7FF, ``extended`` False: the bench's acceptance filters), so that
        :meth:`recv` tests a frame by one set lookup instead of python-can's loop over the
        filters; the same frames pass."""
        self._accept = None
        if filters and all(f.get("extended") is False and f["can_mask"] == 0x7FF
                           for f in filters):
            self._accept = frozenset(f["can_id"] & 0x7FF for f in filters)

    def _passes(self, msg: can.Message) -> bool:
        """Whether ``msg`` passes the filters (``BusABC._matches_filters``)."""
        accept = self._accept
        if accept is None:
            return self._matches_filters(msg)
        # (can_id ^ id) & 0x7FF == 0 for a standard frame, as python-can computes it
        return not msg.is_extended_id and (msg.arbitration_id & 0x7FF) in accept

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """``BusABC.recv`` without its loop and clock reads at ``timeout=0`` (the bench's
        poll): the next frame that passes the filters, or None. Like ``BusABC.recv`` at
        timeout 0, a frame without data (``can.Message`` is falsy then) ends the poll."""
        if timeout != 0.0:
            return super().recv(timeout)
        queue = self._queue
        filters = self._filters
        passes = self._passes
        while queue:
            msg = queue.popleft()
            if filters is None or passes(msg):
                if not msg:
                    return None
                if _LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):
                    _LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
                return msg
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # filter here: BusABC.recv gives up after one non-matching frame at timeout 0
        queue = self._queue
        while queue:
            msg = queue.popleft()
            if self._filters is None or self._passes(msg):
                return msg, True
        return None, False

    @property
    def pending(self) -> int:
        """Frames waiting to be received."""
        return len(self._queue)

    def shutdown(self) -> None:
        if not self._is_shutdown:
            if self in self._peers:
                self._peers.remove(self)
            if not self._peers:
                BenchBus._channels.pop(self._name, None)
            self._queue.clear()
            lifecycle.untrack(self)
        super().shutdown()
