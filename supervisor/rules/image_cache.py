"""Compiled rule sets kept as CLIPS binary images, so loading the same rules again is cheap.

Parsing the rules costs about a second: CLIPS reads the source one character at a time and
asks every I/O router (the supervisor's capturing router is a Python callback) about each
one. A process that builds many engines from the same files (rule test cases, the bench's
supervisors, campaigns, replays) pays that again for every engine. After the first load
checked the rules, their environment is ``bsave``d once; a later load of byte-identical files
``bload``s that image (milliseconds) and reuses the first load's result. Only rule sets that
loaded without a problem are kept, so every problem is still reported by a real parse; a
changed file is a new key (the key is the files' paths and contents, not their times).

The images live in one temporary directory of this process, removed at exit. A forked child
(a campaign worker) starts a cache of its own. Where no image can be written (a read-only
``/tmp``) loading simply parses again.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import clips

from supervisor.rules.source import CaptureRouter, LoadResult, rule_files

__all__ = ["cache_key", "clear", "has_image", "load_image", "store_image"]

#: At most this many rule sets are kept (a test run uses a handful).
MAX_IMAGES = 32


@dataclass(frozen=True, slots=True)
class _Image:
    path: Path
    loaded: LoadResult


class _Cache:
    def __init__(self) -> None:
        self.pid = os.getpid()
        self.dir: Path | None = None
        self.images: dict[str, _Image] = {}
        self.failed = False

    def directory(self) -> Path | None:
        if self.dir is None and not self.failed:
            try:
                self.dir = Path(tempfile.mkdtemp(prefix="supervisor-rules-"))
            except OSError:
                self.failed = True
                return None
            atexit.register(shutil.rmtree, self.dir, True)
        return self.dir


_cache = _Cache()


def _current() -> _Cache:
    global _cache
    if _cache.pid != os.getpid():  # forked: the parent owns (and removes) its files
        _cache = _Cache()
    return _cache


def cache_key(rules: Path | Sequence[Path], allow_override: bool) -> str | None:
    """A key naming these rule files' exact contents, or None if one cannot be read."""
    h = hashlib.sha256(b"override" if allow_override else b"strict")
    files = rule_files(rules)
    if not files:
        return None
    for path in files:
        try:
            data = path.read_bytes()
        except OSError:
            return None
        h.update(str(path.resolve()).encode() + b"\0" + len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def has_image(key: str | None) -> bool:
    """True when a rule set is stored under ``key`` (it loaded without a problem)."""
    return key is not None and key in _current().images


def load_image(key: str | None) -> tuple[clips.Environment, CaptureRouter, LoadResult] | None:
    """A fresh environment holding the rule set stored under ``key`` (reset, so its
    ``deffacts`` are asserted), with a capturing router; None if there is no such image."""
    if key is None:
        return None
    cache = _current()
    image = cache.images.get(key)
    if image is None:
        return None
    env = clips.Environment()
    router = CaptureRouter()
    env.add_router(router)
    try:
        env.load(str(image.path), binary=True)
        env.reset()
    except clips.CLIPSError:
        del cache.images[key]
        return None
    if router.take_errors().strip():
        del cache.images[key]
        return None
    return env, router, image.loaded


def store_image(key: str | None, env: clips.Environment, router: CaptureRouter,
                loaded: LoadResult) -> None:
    """Keep ``env``'s constructs (a rule set that loaded without a problem) under ``key``.

    A failed save leaves no message behind in ``router`` (it would read as a rule error)."""
    if key is None or loaded.problems:
        return
    cache = _current()
    if key in cache.images:
        return
    directory = cache.directory()
    if directory is None:
        return
    if len(cache.images) >= MAX_IMAGES:
        oldest = next(iter(cache.images))
        cache.images.pop(oldest).path.unlink(missing_ok=True)
    path = directory / f"{key[:32]}.bin"
    # Slot constraints go into the image only with dynamic constraint checking on (CLIPS
    # warns otherwise); it is switched back at once, so this environment runs as parsed.
    checking = env.eval("(get-dynamic-constraint-checking)")
    try:
        env.eval("(set-dynamic-constraint-checking TRUE)")
        env.save(str(path), binary=True)
        saved = path.is_file() and not router.take_errors().strip()
    except (clips.CLIPSError, OSError):
        saved = False
    finally:
        env.eval(f"(set-dynamic-constraint-checking {checking})")
    router.take_errors()
    router.warnings.clear()
    if saved:
        cache.images[key] = _Image(path, loaded)


def clear() -> None:
    """Forget every image (tests)."""
    cache = _current()
    for image in cache.images.values():
        image.path.unlink(missing_ok=True)
    cache.images.clear()
