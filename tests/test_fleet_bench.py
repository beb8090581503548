"""``hil-bench fly FLEETDIR`` flies exactly what ``supervisor fleet plan`` wrote: every
supervisor runs with its own bundle (config, formation, mission, rules), and a fleet that
does not check is not flown (issue 13, item 4)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from hil.bench import Bench
from hil.cli.main import main as bench_main
from hil.metrics import compute_metrics
from hil.scenario import load_scenario
from supervisor.cli.main import main
from supervisor.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("alpha", "bravo", "charlie")


@pytest.fixture
def fleet(tmp_path: Path) -> Path:
    shutil.copy(ROOT / "hil/scenarios/missions/field_1km2.toml", tmp_path / "field.toml")
    (tmp_path / "fleet.toml").write_text(
        'name = "north"\n[formation]\nkind = "v"\n[survey]\narea = "field.toml"\n'
        "alt = 300.0\nswath = 40.0\n"
        + "".join(f'[[aircraft]]\nid = {i}\nname = "{n}"\n' for i, n in enumerate(NAMES)))
    out = tmp_path / "fleet"
    assert main(["fleet", "plan", str(tmp_path / "fleet.toml"), "--out", str(out)]) == 0
    return out


def test_a_fleet_directory_flies_its_bundles(fleet: Path) -> None:
    sc = load_scenario(fleet).with_(duration_s=90.0)
    assert sc.fleet_dir == fleet and sc.mission_file is not None
    manifest = json.loads((fleet / "fleet.json").read_text())
    with Bench(sc) as bench:
        for i, name in enumerate(NAMES):
            s = bench.supervisors[i]
            bundle = fleet / f"aircraft-{name}"
            # its own bundle's files, not the bench's objects
            assert s.config.rules_dir == bundle / "rules"
            assert s.config.mission_file == bundle / "mission.toml"
            assert s.config.formation_file == bundle / "formation.json"
            assert f"{s.config_id.formation:06x}" == manifest["config_id"]["formation"]
            assert f"{s.config_id.mission:06x}" == manifest["config_id"]["mission"]
        res = bench.run()
        verdicts = {p: bench.supervisors[1].config_watch.verdict(p) for p in (0, 2)}
    m = compute_metrics(res)
    assert verdicts == {0: "same", 2: "same"}
    assert m["aircraft"]["alpha"]["mode_percent"]["navigation"] > 90.0  # its mission
    for n in ("bravo", "charlie"):
        assert m["aircraft"][n]["mode_percent"]["maintain"] > 50.0
    assert m["min_separation_after_join_m"] > 15.0


def test_a_fleet_that_does_not_check_is_not_flown(fleet: Path) -> None:
    cfg = fleet / "aircraft-charlie/supervisor.toml"
    cfg.write_text(cfg.read_text().replace("id = 2", "id = 1"))
    with pytest.raises(ScenarioError) as ei, Bench(load_scenario(fleet)):
        pass
    assert "fleet.dir" in str(ei.value) and "aircraft.id 1 is also" in str(ei.value)


def test_fly_on_a_directory_that_is_no_fleet_is_one_line_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert bench_main(["fly", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "not a fleet directory" in err and len(err.strip().splitlines()) == 1
