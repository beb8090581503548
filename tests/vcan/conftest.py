"""Fixtures for the vcan tests: interface names, cansend, ready candump readers."""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Iterator

import pytest
from vcan_tools import CanDump, require_interface, tool


@pytest.fixture
def vcan0() -> str:
    """The first virtual CAN interface."""
    return require_interface("vcan0")


@pytest.fixture
def vcan1() -> str:
    """A second virtual CAN interface, for multi-bus tests."""
    return require_interface("vcan1")


@pytest.fixture
def cansend() -> Callable[[str, str], None]:
    """``cansend(channel, "123#AABB")`` through can-utils; fails on a non-zero exit."""
    exe = tool("cansend")

    def send(channel: str, frame: str) -> None:
        proc = subprocess.run([exe, channel, frame], capture_output=True, text=True,
                              timeout=20, check=False)
        assert proc.returncode == 0, f"cansend {channel} {frame}: {proc.stderr.strip()}"

    return send


@pytest.fixture
def candump() -> Iterator[Callable[..., CanDump]]:
    """Factory ``candump(channel, *filters)`` of ready CanDump readers, stopped after the test."""
    dumps: list[CanDump] = []

    def start(channel: str, *filters: str) -> CanDump:
        d = CanDump(channel, *filters)
        dumps.append(d)
        d.wait_ready()
        return d

    yield start
    for d in dumps:
        d.close()
