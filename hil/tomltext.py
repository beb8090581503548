"""A scenario's TOML data written back as TOML text, so that a changed scenario is a file.

``hil.runconfig.to_toml`` writes sections of plain keys; a scenario also has top-level keys
and arrays of tables (``faults``, ``leader.legs``, ``wind.changes``). Here top-level keys come
first (arrays of tables as arrays of inline tables, valid TOML), then one ``[section]`` per
table; a read back with :mod:`tomllib` gives the same data.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from supervisor.tomlwrite import toml_value


def dumps(data: Mapping[str, Any], comment: str = "") -> str:
    """``data`` (as :func:`tomllib.loads` returns it; no non-finite floats) as TOML text."""
    lines = [f"# {line}" for line in comment.splitlines()]
    tables = {k: v for k, v in data.items() if isinstance(v, Mapping)}
    for k, v in data.items():
        if k not in tables:
            lines.append(f"{k} = {toml_value(v)}")
    for name, body in tables.items():
        lines.append("")
        lines.append(f"[{name}]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in body.items())
    return "\n".join(lines) + "\n"
