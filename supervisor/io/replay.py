"""A recorded CAN log as a bus: the ``replay`` backend of the supervisor's one bus interface.

``read_log`` reads a whole log with python-can's own readers (``can.LogReader``: candump
``-L`` ``.log``, Vector ``.asc``, ``.blf``, and their compressed forms) and checks it, so a
replay starts only on a log it can finish: a line python-can cannot parse, a frame whose
length disagrees with its DLC, a text log cut off mid-line, or time running backwards is a
``LogError`` naming the file and the line (text logs) or frame (binary logs).

``ReplayBus`` is a python-can bus (``can.BusABC``) over such frames for lock-step replay,
in the manner of the bench's ``BenchBus``: ``release(i)`` makes the next frames of the log
receivable, ``recv(0)`` hands them out in log order and never waits (in lock step a frame
not released will not arrive while the caller blocks), and ``send`` keeps what the replayed
supervisor sends (``sent``) instead of putting it anywhere. ``now`` is the timestamp of the
frame last handed out, so an ``IOManager`` whose clock is ``bus.clock`` stamps each frame
with its recorded time: no wall clock anywhere.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import can

from supervisor.errors import LogError

#: Suffixes python-can reads (``can.LogReader``), compressed ``.gz`` variants included.
LOG_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc", ".mf4")
_TEXT_SUFFIXES = (".log", ".asc", ".csv", ".trc")


def _line_of(path: Path, frame_index: int) -> int | None:
    """The line of the ``frame_index``-th (0-based) frame of a candump ``-L`` log: python-can
    yields one frame per non-empty line, so the line is found by counting."""
    if path.suffix.lower() != ".log":
        return None
    try:
        with path.open(encoding="utf-8", errors="replace") as f:
            seen = -1
            for lineno, line in enumerate(f, 1):
                if line.strip():
                    seen += 1
                    if seen == frame_index:
                        return lineno
    except OSError:
        return None
    return None


def log_position(path: Path, index: int) -> str:
    """``FILE:LINE`` of the ``index``-th frame of a candump log, else ``FILE: frame N``."""
    line = _line_of(path, index)
    return f"{path}:{line}" if line is not None else f"{path}: frame {index + 1}"


def read_log(path: str | Path) -> list[can.Message]:
    """Every frame of the log at ``path``, checked.

    Raises ``LogError`` (a ``ValueError``) with the file and line or frame: unreadable or
    unknown format, a line or record that does not parse, a frame whose data length is not
    its DLC (a line cut short), a text log whose last line has no end (truncated while
    written), time going backwards.
    """
    p = Path(path)
    if not p.is_file():
        raise LogError(f"{p}: log file not found")
    frames: list[can.Message] = []
    try:
        reader = can.LogReader(p)
    except ValueError as exc:  # python-can's "unknown file type"
        raise LogError(f"{p}: cannot read this log format ({exc}); known: "
                       f"{', '.join(LOG_SUFFIXES)}") from exc
    except OSError as exc:
        raise LogError(f"{p}: cannot open: {exc}") from exc
    index = 0
    last_t = -float("inf")
    try:
        with reader:
            for msg in reader:
                if not msg.is_error_frame and not msg.is_remote_frame and \
                        len(msg.data) != msg.dlc:
                    raise LogError(f"{log_position(p, index)}: frame "
                                   f"0x{msg.arbitration_id:03X} has {len(msg.data)} data "
                                   f"bytes for DLC {msg.dlc} (corrupt or cut short)")
                if msg.timestamp < last_t:
                    raise LogError(f"{log_position(p, index)}: time goes backwards "
                                   f"({msg.timestamp:.6f} after {last_t:.6f})")
                last_t = msg.timestamp
                index += 1
                frames.append(msg)
    except LogError:
        raise
    except Exception as exc:  # the readers raise ValueError, struct.error, IndexError, ...
        raise LogError(f"{log_position(p, index)}: cannot parse: {type(exc).__name__}: "
                       f"{exc}") from exc
    if p.suffix.lower() in _TEXT_SUFFIXES and index:
        _check_text_end(p, index)
    return frames


def _check_text_end(path: Path, frames: int) -> None:
    """A text log's last line must be complete: a writer killed mid-line leaves it open."""
    try:
        with path.open("rb") as f:
            f.seek(0, 2)
            if f.tell() == 0:
                return
            f.seek(-1, 2)
            last = f.read(1)
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc}") from exc
    if last not in (b"\n", b"\r"):
        line = _line_of(path, frames - 1)
        where = f"{path}:{line}" if line is not None else str(path)
        raise LogError(f"{where}: truncated: the last line has no end (log cut off while "
                       "written)")


class ReplayBus(can.BusABC):
    """A recorded log as a lock-step bus (see the module docstring).

    ``frames`` are the frames the replayed node receives, in log order.
    """

    def __init__(self, frames: Sequence[can.Message], channel: str = "replay",
                 **kwargs: Any) -> None:
        self._frames = frames
        self._next = 0
        self._queue: deque[can.Message] = deque()
        self.now = frames[0].timestamp if frames else 0.0
        self.sent: list[can.Message] = []
        self.channel_info = f"replay of {len(frames)} frames"
        super().__init__(channel=channel, **kwargs)

    def release(self, upto: int) -> None:
        """Make the log's frames before index ``upto`` receivable (those not yet released)."""
        frames, queue = self._frames, self._queue
        for i in range(self._next, min(upto, len(frames))):
            queue.append(frames[i])
        self._next = max(self._next, upto)

    def clock(self) -> float:
        """The recorded time of the frame last received (s, the log's clock)."""
        return self.now

    def set_time(self, t: float) -> None:
        """Move the clock to ``t`` (the tick's time, between frames)."""
        self.now = t

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Keep ``msg`` (stamped with the replay clock) in ``sent``."""
        if self._is_shutdown:
            raise can.CanOperationError("the replay bus is shut down")
        msg.timestamp = self.now
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        queue = self._queue
        while queue:
            msg = queue.popleft()
            if self._filters is None or self._matches_filters(msg):
                self.now = msg.timestamp
                return msg, True
        return None, False
