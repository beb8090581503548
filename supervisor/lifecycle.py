"""Bookkeeping of open resources (buses, rule engines, simulators).

Every class that holds an OS or library resource registers itself on open and unregisters
on ``shutdown()``. The test suite's autouse fixture fails any test that leaves one open, so a
leaked bus or simulator is a test failure, not a mystery later.
"""

from __future__ import annotations

import threading
import weakref
from typing import Any

_lock = threading.Lock()
_open: dict[int, tuple[str, weakref.ref[Any]]] = {}


def track(obj: object, what: str) -> None:
    """Record that ``obj`` holds an open resource described by ``what``."""
    with _lock:
        _open[id(obj)] = (what, weakref.ref(obj))


def untrack(obj: object) -> None:
    """Record that ``obj`` released its resource (idempotent)."""
    with _lock:
        _open.pop(id(obj), None)


def open_resources() -> list[str]:
    """Descriptions of resources still open (objects alive and not shut down)."""
    with _lock:
        alive = [(k, w, r) for k, (w, r) in _open.items() if r() is not None]
        for k in [k for k, (_, r) in _open.items() if r() is None]:
            del _open[k]
    return [w for _, w, _ in alive]


def forget_all() -> None:
    """Drop every record (used by the test fixture after reporting a leak)."""
    with _lock:
        _open.clear()
