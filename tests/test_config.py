"""The supervisor config: strict, one line per problem naming the field, and ``check``."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from supervisor.app import Supervisor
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
    assert cfg.position_tau_s == 1.0  # the own position filter's default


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
    ('[aircraft]\nname = "a"\nid = 1\n[state]\nposition_tau_s = -1\n', "state.position_tau_s"),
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
    assert "aircraft.id is 9" in err and "Traceback" not in err


# -- one validation path: what check runs is what Supervisor.__init__ runs ------------------

def _supervisor(cfg_path: Path) -> Supervisor:
    """A Supervisor built from the config file (the bus is never opened)."""
    from supervisor.io.contract import Contract
    from supervisor.io.manager import IOManager

    cfg = load_config(cfg_path)
    io = IOManager(Contract.load(cfg.dbc), cfg.can, threaded=False)
    return Supervisor(cfg, io)


def test_avoidance_deg_keys_check_and_start(
        good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The documented ``*_deg`` keys reached ``AvoidanceParams(**table)`` as unknown keyword
    arguments: a TypeError at start-up that check did not see."""
    good.write_text(GOOD + "\n[avoidance]\nparams = { max_heading_offset_deg = 90, "
                           "heading_step_deg = 15, horizon_s = 8.0 }\n")
    assert main(["check", "--config", str(good)]) == 0, capsys.readouterr().err
    sup = _supervisor(good)
    try:
        p = sup.avoidance.params
        assert p.max_heading_offset == pytest.approx(math.radians(90))
        assert p.heading_step == pytest.approx(math.radians(15)) and p.horizon_s == 8.0
        assert p.personal_space == 15.0 and p.emergency_space == 5.0  # drone "2" of v_3
    finally:
        sup.shutdown()


@pytest.mark.parametrize(("table", "key"), [
    ("horizon_s = -1.0", "avoidance.params.horizon_s"),
    ("heading_step = 0.2", "avoidance.params.heading_step"),  # radians are not a config key
    ("colour = 3", "avoidance.params: unknown key 'colour'"),
    ("personal_space = 30.0", "avoidance.params.personal_space: set per drone in the formation"),
    ("vertical_separation = 4.0", "avoidance.params.vertical_separation"),  # <= emergency 5
])
def test_bad_avoidance_params_are_one_line_at_check(
        good: Path, capsys: pytest.CaptureFixture[str], table: str, key: str) -> None:
    good.write_text(GOOD + f"\n[avoidance]\nparams = {{ {table} }}\n")
    assert main(["check", "--config", str(good)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{good}: {key}"), lines
    with pytest.raises(ConfigProblems) as ei:  # and the supervisor refuses it the same way
        _supervisor(good)
    assert ei.value.problems == lines


def test_bad_formation_params_refused_by_check_and_supervisor(
        good: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good.write_text(GOOD.replace('algorithm = "thesis"',
                                 'algorithm = "thesis"\nparams = { lookahead_s = 3.0 }'))
    assert main(["check", "--config", str(good)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"{good}: formation.params:" in lines[0], lines
    assert "lookahead_s" in lines[0]
    with pytest.raises(ConfigProblems):
        _supervisor(good)


# -- formation.drone: which entry is mine --------------------------------------------------

@pytest.mark.parametrize(("aircraft", "formation", "why"), [
    # the example config's name with v_3: there is no drone "uav1" (id 1 used to pick "2")
    ('name = "uav1"\nid = 1', 'file = "formations/v_3.json"',
     "formation.drone: 'uav1' is not a drone of formation v_3"),
    ('name = "uav1"\nid = 1', 'file = "formations/v_3.json"\ndrone = "3"',
     "formation.drone: drone '3' of formation v_3 has id 2, but aircraft.id is 1"),
])
def test_formation_entry_name_and_id_must_agree(
        good: Path, capsys: pytest.CaptureFixture[str], aircraft: str, formation: str,
        why: str) -> None:
    text = GOOD.replace('name = "2"\nid = 1', aircraft).replace(
        'file = "formations/v_3.json"\ndrone = "2"', formation)
    good.write_text(text)
    assert main(["check", "--config", str(good)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [f"{good}: {why} (drones: '1' (id 0), '2' (id 1), '3' (id 2))"
                     if "not a drone" in why else f"{good}: {why}"], lines


def test_formation_drone_selects_the_entry(good: Path) -> None:
    good.write_text(GOOD.replace('name = "2"', 'name = "uav1"'))  # drone = "2", id 1
    assert main(["check", "--config", str(good)]) == 0
    sup = _supervisor(good)
    try:
        me = sup._me()
        assert me is not None and me.name == "2" and me.aircraft_id == 1
    finally:
        sup.shutdown()


def test_position_filter_time_constant_reaches_the_state_manager(good: Path) -> None:
    """``[state] position_tau_s`` sets the own position filter; 0 takes the raw fixes."""
    good.write_text(GOOD + "\n[state]\nposition_tau_s = 0\n")
    cfg = load_config(good)
    assert cfg.position_tau_s == 0.0
    assert _supervisor(good).state.position_filter.params.tau_s == 0.0
