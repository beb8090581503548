"""What an installed supervisor finds without the source tree: the DBC and the rules."""

from __future__ import annotations

import tomllib
from pathlib import Path

from supervisor.app import SHIPPED_RULES
from supervisor.io.contract import default_dbc_path

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_rules_are_the_repository_rules_inside_the_package() -> None:
    pkg = ROOT / "supervisor"
    assert SHIPPED_RULES.resolve() == (ROOT / "rules").resolve()
    assert pkg in SHIPPED_RULES.parents  # packaged path, not the repository's
    clp = sorted(p.name for p in SHIPPED_RULES.glob("*.clp"))
    assert clp and clp == sorted(p.name for p in (ROOT / "rules").glob("*.clp"))


def test_package_data_globs_cover_the_data_files() -> None:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    globs = cfg["tool"]["setuptools"]["package-data"]["supervisor"]
    found = {g: list((ROOT / "supervisor").glob(g)) for g in globs}
    assert found["data/rules/*.clp"] and found["data/*.dbc"], found
    assert default_dbc_path().read_bytes() == (ROOT / "can_dbc" / "uav_formation.dbc").read_bytes()


def test_every_declared_dependency_is_used() -> None:
    """Issue 11: sdnotify was declared but never imported (supervisor/notify.py speaks the
    protocol itself). Each dependency is imported by the package, or named here with the
    reason it is needed without an import."""
    import re

    root = Path(__file__).resolve().parents[1]
    deps = tomllib.loads((root / "pyproject.toml").read_text())["project"]["dependencies"]
    names = {re.split(r"[<>=!~ \[]", d, maxsplit=1)[0].lower() for d in deps}
    imports = {"python-can": "can", "cantools": "cantools", "clipspy": "clips",
               "numpy": "numpy", "pymap3d": "pymap3d",
               "pymavlink": "pymavlink", "shapely": "shapely"}
    without_import = {"pyserial": "python-can's slcan interface (USB-serial adapters) and "
                      "pymavlink's serial telemetry radios"}
    assert names == set(imports) | set(without_import), names
    source = "\n".join(p.read_text() for d in ("supervisor", "hil")
                       for p in (root / d).rglob("*.py"))
    for dist, module in imports.items():
        assert re.search(rf"^\s*(import|from) {module}\b", source, re.M), dist


def test_tools_test_sh_runs_mypy_on_the_package() -> None:
    """mypy was configured but never run; tools/test.sh runs it on pyproject's files."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert {"supervisor", "hil"} <= set(cfg["tool"]["mypy"]["files"])
    script = (ROOT / "tools" / "test.sh").read_text()
    assert '.venv/bin/python -m mypy || failed+=("mypy")' in script
