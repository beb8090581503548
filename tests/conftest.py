"""Shared fixtures: every test must close what it opens."""

from __future__ import annotations

import gc
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from supervisor import lifecycle
from supervisor.formation.spec import FormationSpec, load_formation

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


@pytest.fixture
def rules_copy(tmp_path: Path) -> Path:
    """A private copy of the shipped rules' ``*.clp`` files to add broken files to (the
    rule-authoring tests, which need the cases too, copy the whole directory)."""
    d = tmp_path / "rules"
    d.mkdir()
    for f in (Path(__file__).resolve().parents[1] / "rules").glob("*.clp"):
        shutil.copy(f, d / f.name)
    return d


@pytest.fixture
def v3() -> FormationSpec:
    """The shipped V of three (``supervisor/data/formations/v_3.json``)."""
    return load_formation(Path(__file__).resolve().parents[1] / "supervisor" / "data"
                          / "formations" / "v_3.json")
