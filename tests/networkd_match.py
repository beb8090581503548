"""Which deploy/network file systemd-networkd applies to a link, and what it sets.

A small model of networkd's rules for the keys the shipped files use: the first ``.network``
file in lexical order whose ``[Match]`` matches wins (``Name=`` and ``Driver=`` are lists of
shell globs; a link without a driver never matches a ``Driver=``), and ``RestartSec=`` is a
time span sent to the kernel as ``restart-ms``.
"""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path

NETWORK = Path(__file__).resolve().parents[1] / "deploy" / "network"


def unit_items(path: Path) -> dict[str, list[tuple[str, str]]]:
    """Sections of a systemd unit or .network file as (key, value) lists (keys may
    repeat)."""
    out: dict[str, list[tuple[str, str]]] = {}
    current = ""
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            current = line.strip("[]")
            out.setdefault(current, [])
            continue
        key, _, value = line.partition("=")
        out[current].append((key.strip(), value.strip()))
    return out


def sections(path: Path) -> dict[str, dict[str, str]]:
    """A .network file's sections (last value of a key wins, as for these keys in networkd)."""
    return {name: dict(items) for name, items in unit_items(path).items()}


def matches(match: dict[str, str], name: str, driver: str) -> bool:
    for key, subject in (("Name", name), ("Driver", driver)):
        globs = match.get(key, "").split()
        if globs and (not subject or not any(fnmatch.fnmatchcase(subject, g)
                                             for g in globs)):
            return False
    return True


def chosen(name: str, driver: str, directory: Path = NETWORK) -> Path | None:
    """The file networkd applies to link ``name`` with ``driver``."""
    for path in sorted(directory.glob("*.network")):
        if matches(sections(path).get("Match", {}), name, driver):
            return path
    return None


def restart_ms(can: dict[str, str]) -> int:
    """``RestartSec=`` as the kernel gets it (ms; 0 when unset). networkd's time spans."""
    value = can.get("RestartSec", "").strip()
    if not value or value in ("0", "infinity"):
        return 0
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*(ms|s|sec|)", value)
    assert m, f"RestartSec={value} not understood by this test"
    return round(float(m.group(1)) * (1 if m.group(2) == "ms" else 1000))
