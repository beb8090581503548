"""Shared fixtures: every test must close what it opens."""

from __future__ import annotations

import gc
from collections.abc import Iterator

import pytest

from supervisor import lifecycle

pytest_plugins = ["vcan_plugin"]


@pytest.fixture(autouse=True)
def no_leaked_resources() -> Iterator[None]:
    """Fail a test that leaves a bus, rule engine or simulator open."""
    lifecycle.forget_all()
    yield
    gc.collect()
    leaked = lifecycle.open_resources()
    lifecycle.forget_all()
    if leaked:
        pytest.fail("test left resources open (call shutdown()): " + ", ".join(leaked))
