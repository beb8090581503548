"""``supervisor fleet plan|check``: one bundle per aircraft from a fleet file, the set
checked for consistency; bad fleets are one line, exit 2, nothing written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from supervisor.cli.main import main
from supervisor.config import load_config
from supervisor.fleet.identity import ConfigId
from supervisor.formation.spec import load_formation
from supervisor.navigation.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
FLEET = """name = "north field"
[formation]
kind = "v"
[survey]
area = "field.toml"
alt = 300.0
swath = 40.0
[[aircraft]]
id = 0
name = "alpha"
role = "camera"
[[aircraft]]
id = 1
name = "bravo"
channel = "can1"
[[aircraft]]
id = 2
name = "charlie"
"""


@pytest.fixture
def fleet_file(tmp_path: Path) -> Path:
    shutil.copy(ROOT / "hil/scenarios/missions/field_1km2.toml", tmp_path / "field.toml")
    p = tmp_path / "fleet.toml"
    p.write_text(FLEET)
    return p


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_plan_writes_consistent_bundles_that_check_ok(
        fleet_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    rc, text, err = run(capsys, "fleet", "plan", str(fleet_file), "--out", str(out))
    assert rc == 0, err
    assert "leader alpha" in text
    for name, ident in (("alpha", 0), ("bravo", 1), ("charlie", 2)):
        cfg = load_config(out / f"aircraft-{name}" / "supervisor.toml")
        assert cfg.aircraft_id == ident and cfg.formation_drone == name
        assert cfg.formation_file is not None and cfg.mission_file is not None
        spec = load_formation(cfg.formation_file)
        assert spec.drone(name).aircraft_id == ident
        assert load_mission(cfg.mission_file).geofence is not None
        assert (out / f"aircraft-{name}" / "rules" / "failsafe.clp").is_file()
    assert load_formation(out / "aircraft-bravo/formation.json").leader_name == "alpha"
    manifest = json.loads((out / "fleet.json").read_text())
    assert [a["name"] for a in manifest["aircraft"]] == ["alpha", "bravo", "charlie"]
    # the identity each supervisor will broadcast is the one the plan wrote down
    want = ConfigId.of(load_formation(out / "aircraft-alpha/formation.json"),
                       load_mission(out / "aircraft-alpha/mission.toml"))
    assert manifest["config_id"] == {"formation": f"{want.formation:06x}",
                                     "mission": f"{want.mission:06x}"}
    assert f"SUP_OwnConfig says {want}" in text
    rc, text, _ = run(capsys, "fleet", "check", str(out))
    assert rc == 0 and text.strip().endswith(": ok")


def test_check_finds_a_mismatched_formation_and_duplicate_id(
        fleet_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert run(capsys, "fleet", "plan", str(fleet_file), "--out", str(out))[0] == 0
    f = out / "aircraft-charlie/formation.json"
    doc = json.loads(f.read_text())
    doc["description"] = "edited by hand"
    f.write_text(json.dumps(doc))
    cfg = out / "aircraft-bravo/supervisor.toml"
    cfg.write_text(cfg.read_text().replace("id = 1", "id = 0"))
    rc, text, _ = run(capsys, "fleet", "check", str(out))
    assert rc == 2
    assert "different formations" in text
    assert "aircraft.id 0 is also" in text


@pytest.mark.parametrize(("edit", "expect"), [
    (("id = 2", "id = 1"), "duplicate aircraft id 1"),
    (('kind = "v"', 'kind = "echelon_right"'), "cannot turn"),
    (("alt = 300.0\nswath = 40.0", "alt = 150.0\ncamera = [23.5, 15.6, 16.0]"),
     "height above ground"),
])
def test_bad_fleet_is_one_line_exit_2_nothing_written(
        fleet_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        edit: tuple[str, str], expect: str) -> None:
    fleet_file.write_text(FLEET.replace(*edit))
    out = tmp_path / "out"
    rc, _, err = run(capsys, "fleet", "plan", str(fleet_file), "--out", str(out))
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and expect in err
    assert not out.exists()
