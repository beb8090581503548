"""The supervisor configs of a bench flight, written next to its CAN logs.

A bench log replays (``supervisor replay can-NAME.log --config supervisor-NAME.toml``) only
with the config and formation its supervisor flew with; the in-process bench builds them in
memory, so with a log directory it also writes them there: ``formation.json`` and one
``supervisor-NAME.toml`` per aircraft, the same settings as TOML, read back with the
supervisor's own loader (a config the service would refuse fails here, with its message).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from supervisor.config import load_config
from supervisor.formation.spec import FormationSpec
from supervisor.tomlwrite import toml_value

FORMATION_FILE = "formation.json"


def config_name(aircraft_name: str) -> str:
    """The file name of an aircraft's supervisor config in a run directory."""
    return f"supervisor-{aircraft_name}.toml"


def to_toml(data: Mapping[str, Mapping[str, Any]], comment: str = "") -> str:
    """``data`` (sections of keys) as TOML text; values: numbers, strings, lists, tables."""
    lines = [f"# {comment}"] if comment else []
    for section, body in data.items():
        lines.append(f"[{section}]")
        lines.extend(f"{k} = {toml_value(v)}" for k, v in body.items())
        lines.append("")
    return "\n".join(lines)


def write_configs(run_dir: Path, formation: FormationSpec,
                  configs: Mapping[str, Mapping[str, Mapping[str, Any]]],
                  comment: str = "") -> dict[str, Path]:
    """Write ``formation.json`` and each aircraft's config (``configs``: name -> sections,
    as ``supervisor.config.parse_config`` takes them), the formation file set in each;
    returns the config file of each aircraft name."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / FORMATION_FILE).write_text(formation.to_json(), encoding="utf-8")
    out: dict[str, Path] = {}
    for name, data in configs.items():
        sections = {k: dict(v) for k, v in data.items()}
        sections.setdefault("formation", {}).update(file=FORMATION_FILE, drone=name)
        path = run_dir / config_name(name)
        path.write_text(to_toml(sections, comment), encoding="utf-8")
        load_config(path)
        out[name] = path
    return out
