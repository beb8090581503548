"""The supervisor config: strict, one line per problem naming the field, and ``check``."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from supervisor.cli.main import main
from supervisor.config import ConfigProblems, load_config
from supervisor.errors import ConfigError

DATA = Path(__file__).resolve().parents[1] / "supervisor" / "data"

GOOD = """
[aircraft]
name = "2"
id = 1
home = [45.27, 27.96, 300.0]

[can]
interface = "virtual"
channel = "cfgtest"
bitrate = 250000

[formation]
file = "formations/v_3.json"
drone = "2"
algorithm = "thesis"

[loop]
rate_hz = 20
heartbeat_hz = 2
own_state_hz = 5

[limits]
max_bank_deg = 30

[timeouts]
leader_stale_s = 1.5
"""

BROKEN = """
[aircraft]
name = "2"
id = 99

[can]
interface = "nosuchbus"
bitrate = 333333
colour = "red"

[formation]
file = "missing.json"

[loop]
rate_hz = 1000
heartbeat_hz = "fast"

[limits]
max_bank_deg = true

[weather]
wind = 3
"""


@pytest.fixture
def good(tmp_path: Path) -> Path:
    (tmp_path / "formations").mkdir()
    shutil.copy(DATA / "formations" / "v_3.json", tmp_path / "formations" / "v_3.json")
    p = tmp_path / "supervisor.toml"
    p.write_text(GOOD)
    return p


def test_valid_config_loads_with_paths_relative_to_the_file(good: Path) -> None:
    cfg = load_config(good)
    assert cfg.name == "2" and cfg.aircraft_id == 1
    assert cfg.formation_file == good.parent / "formations" / "v_3.json"
    assert cfg.formation_file.is_file()
    assert cfg.formation_drone == "2"
    assert cfg.algorithm == "thesis"
    assert cfg.can.interface == "virtual" and cfg.can.channel == "cfgtest"
    assert cfg.can.bitrate == 250_000
    assert cfg.loop_hz == 20.0 and cfg.own_state_hz == 5.0
    assert cfg.limits.max_bank == pytest.approx(math.radians(30))  # degrees in, radians inside
    assert cfg.timeouts.leader_stale_s == 1.5
    assert cfg.home == (45.27, 27.96, 300.0)


def test_relative_paths_do_not_depend_on_the_working_directory(
        good: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load_config(good).formation_file == good.parent / "formations" / "v_3.json"


def _problems(tmp_path: Path, text: str) -> list[str]:
    p = tmp_path / "broken.toml"
    p.write_text(text)
    with pytest.raises(ConfigProblems) as ei:
        load_config(p)
    assert isinstance(ei.value, ConfigError) and isinstance(ei.value, ValueError)
    for line in ei.value.problems:
        assert line.startswith(f"{p}: ")
        assert "\n" not in line
    return [line.split(": ", 1)[1] for line in ei.value.problems]


def _one(problems: list[str], prefix: str) -> str:
    hits = [x for x in problems if x.startswith(prefix)]
    assert len(hits) == 1, (prefix, problems)
    return hits[0]


def test_broken_config_names_every_problem_once(tmp_path: Path) -> None:
    probs = _problems(tmp_path, BROKEN)
    assert "unknown section [weather]" in _one(probs, "unknown section [weather]")
    assert "unknown key" in _one(probs, "can.colour")
    assert "[0, 15]" in _one(probs, "aircraft.id")
    assert "nosuchbus" in _one(probs, "can.interface")
    assert "333333" in _one(probs, "can.bitrate")
    assert "missing.json" in _one(probs, "formation.file")
    assert "1000" in _one(probs, "loop.rate_hz")
    assert "must be a number" in _one(probs, "loop.heartbeat_hz")
    assert "must be a number" in _one(probs, "limits.max_bank_deg")  # a bool is not a number
    assert len(probs) == 9, probs


@pytest.mark.parametrize(("text", "field"), [
    ('[aircraft]\nname = 3\nid = 1\n', "aircraft.name"),
    ('[aircraft]\nname = "a"\nid = "one"\n', "aircraft.id"),
    ('[aircraft]\nname = "a"\n', "aircraft.id: required"),
    ('[aircraft]\nname = "a"\nid = -1\n', "aircraft.id"),
    ('[aircraft]\nname = "a"\nid = 1\nhome = [1, 2]\n', "aircraft.home"),
    ('[aircraft]\nname = "a"\nid = 1\n[can]\nchannel = ""\n', "can.channel"),
    ('[aircraft]\nname = "a"\nid = 1\n[formation]\nalgorithm = "magic"\n',
     "formation.algorithm"),
    ('[aircraft]\nname = "a"\nid = 1\n[timeouts]\nready_grace_s = 0\n',
     "timeouts.ready_grace_s"),
    ('[aircraft]\nname = "a"\nid = 1\n[timeouts]\nsuccession_grace_s = "3"\n',
     "timeouts.succession_grace_s"),
    ('[aircraft]\nname = "a"\nid = 1\n[timeouts]\nsuccession_grace_s = 0.1\n',
     "timeouts.succession_grace_s: 0.1 must exceed two radio broadcast periods"),
    ('[aircraft]\nname = "a"\nid = 1\n[timeouts]\nrejoin_confirm_s = 20\n',
     "timeouts: rejoin_confirm_s must be below leader_lost_s"),
    ('[aircraft]\nname = "a"\nid = 1\n[rules]\ndir = "nowhere"\n', "rules.dir"),
    ('[aircraft]\nname = "a"\nid = 1\n[limits]\nmin_speed = 30\ncruise_speed = 20\n',
     "limits:"),
    ('aircraft = 3\n', "aircraft: must be a table"),
    pytest.param('[aircraft]\nname = "a"\nid = 1\n[can]\noptions = 3\n', "can.options"),
])
def test_each_bad_field_is_named(tmp_path: Path, text: str, field: str) -> None:
    probs = _problems(tmp_path, text)
    assert any(x.startswith(field) for x in probs), probs


def test_toml_syntax_error_and_missing_file_are_config_errors(tmp_path: Path) -> None:
    p = tmp_path / "syntax.toml"
    p.write_text('[aircraft]\nname = "a\n')
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert "TOML syntax error" in str(ei.value) and str(p) in str(ei.value)
    assert "line 2" in str(ei.value)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "absent.toml")


def test_check_broken_config_exits_2_one_line_per_problem(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "broken.toml"
    p.write_text(BROKEN)
    assert main(["check", "--config", str(p)]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 9, lines
    assert all(line.startswith(f"{p}: ") for line in lines)
    assert "Traceback" not in cap.err and "Traceback" not in cap.out


def test_check_syntax_error_exits_2_without_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "syntax.toml"
    p.write_text("[aircraft\n")
    assert main(["check", "--config", str(p)]) == 2
    cap = capsys.readouterr()
    assert len(cap.err.strip().splitlines()) == 1
    assert "TOML syntax error" in cap.err and "Traceback" not in cap.err


def test_check_good_config_exits_0(good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", "--config", str(good)]) == 0
    cap = capsys.readouterr()
    assert "ok" in cap.out
    assert cap.err.strip() == ""


def test_check_reports_aircraft_not_in_formation(
        good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good.write_text(GOOD.replace("id = 1", "id = 9"))
    assert main(["check", "--config", str(good)]) == 2
    err = capsys.readouterr().err
    assert "aircraft.id 9" in err and "Traceback" not in err
