"""``supervisor fleet check``: is a fleet directory one consistent fleet?

Every bundle's config loads; aircraft ids and names are unique; every bundle has the same
formation and the same mission (by content); each aircraft is in the formation under its
name and id; the succession names every aircraft; the mission passes the flyability checks
(fence, speeds, climbs) with the airframe limits of its config.
"""

from __future__ import annotations

from pathlib import Path

from supervisor.config import load_config
from supervisor.errors import ConfigError
from supervisor.fleet.plan import digest
from supervisor.formation.spec import load_formation
from supervisor.navigation.checks import mission_problems
from supervisor.navigation.mission import load_mission


def check_fleet(directory: str | Path) -> list[str]:
    """Every problem of the fleet directory, one line each naming the file (empty: ok)."""
    root = Path(directory)
    bundles = sorted(p for p in root.glob("aircraft-*") if p.is_dir())
    if len(bundles) < 2:
        return [f"{root}: fewer than 2 aircraft-* bundles"]
    problems: list[str] = []
    ids: dict[int, Path] = {}
    names: dict[str, Path] = {}
    f_hash: dict[str, Path] = {}
    m_hash: dict[str, Path] = {}
    for b in bundles:
        cfg_path = b / "supervisor.toml"
        try:
            cfg = load_config(cfg_path)
        except ConfigError as exc:
            problems.append(str(exc))
            continue
        if cfg.aircraft_id in ids:
            problems.append(f"{cfg_path}: aircraft.id {cfg.aircraft_id} is also "
                            f"{ids[cfg.aircraft_id] / 'supervisor.toml'}'s")
        ids[cfg.aircraft_id] = b
        if cfg.name in names:
            problems.append(f"{cfg_path}: aircraft.name {cfg.name!r} is also "
                            f"{names[cfg.name] / 'supervisor.toml'}'s")
        names[cfg.name] = b
        if cfg.formation_file is None or cfg.mission_file is None:
            problems.append(f"{cfg_path}: needs formation.file and mission.file")
            continue
        f_hash.setdefault(digest(cfg.formation_file.read_text(encoding="utf-8")),
                          cfg.formation_file)
        m_hash.setdefault(digest(cfg.mission_file.read_text(encoding="utf-8")),
                          cfg.mission_file)
        try:
            spec = load_formation(cfg.formation_file)
            mission = load_mission(cfg.mission_file)
        except ConfigError as exc:
            problems.append(str(exc))
            continue
        me = spec.drone_by_id(cfg.aircraft_id)
        if me is None or me.name != cfg.formation_drone:
            problems.append(f"{cfg_path}: aircraft {cfg.name!r} (id {cfg.aircraft_id}) is not "
                            f"in {cfg.formation_file} under that name and id")
        missing = {d.name for d in spec.drones} - set(spec.succession)
        if missing:
            problems.append(f"{cfg.formation_file}: succession lacks {', '.join(sorted(missing))}")
        problems.extend(mission_problems(mission, cfg.limits))
    if len(f_hash) > 1:
        problems.append(f"{root}: the bundles fly different formations: "
                        + ", ".join(str(p) for p in f_hash.values()))
    if len(m_hash) > 1:
        problems.append(f"{root}: the bundles fly different missions: "
                        + ", ".join(str(p) for p in m_hash.values()))
    if f_hash and len(f_hash) == 1:
        spec = load_formation(next(iter(f_hash.values())))
        absent = {d.aircraft_id for d in spec.drones} - set(ids)
        if absent:
            problems.append(f"{root}: formation aircraft without a bundle: ids "
                            f"{', '.join(map(str, sorted(absent)))}")
    return problems
