"""The fleet's MAVLink 2 signing key: a file of 64 hex digits (32 bytes), mode 0600.

``generate`` writes one (``supervisor gcs keygen``); ``load`` reads and checks one. A key
readable by others is refused: whoever reads it can command the fleet.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from supervisor.errors import ConfigError, os_error_text

KEY_BYTES = 32


def load(path: Path, source: str = "gcs.key_file") -> bytes:
    """The 32-byte key in ``path``; raises ``ConfigError`` naming ``source`` and the file when
    it is missing, unreadable, not 64 hex digits or readable by group or others."""
    try:
        mode = path.stat().st_mode
        text = path.read_text(encoding="ascii").strip()
    except OSError as exc:
        raise ConfigError(f"cannot read signing key {path}: {os_error_text(exc)}",
                          source) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"cannot read signing key {path}: {exc}", source) from exc
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(f"signing key {path} has mode {stat.S_IMODE(mode):04o}: must be 0600 "
                          f"(chmod 600 {path})", source)
    try:
        key = bytes.fromhex(text)
    except ValueError as exc:
        raise ConfigError(f"signing key {path} is not hex digits", source) from exc
    if len(key) != KEY_BYTES:
        raise ConfigError(f"signing key {path} has {len(key)} bytes, not {KEY_BYTES}", source)
    return key


def generate(path: Path) -> bytes:
    """Write a new random key to ``path`` (created 0600, never overwriting) and return it."""
    key = secrets.token_bytes(KEY_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")
    return key
