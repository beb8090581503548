"""Bench scenarios: strict TOML, each problem named; every shipped scenario loads."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hil.scenario import SCENARIO_DIR, load_scenario, resolve_scenario
from supervisor.errors import ScenarioError

BROKEN = """
name = "broken"
duration_s = 60
colour = "blue"

[formation]
template = "triangle"
count = 3

[start]
heading_deg = 400
altitude = 300

[leader]
legs = []

[[faults]]
kind = "meteor"
at_s = 10
"""


def _problems(tmp_path: Path, text: str) -> list[str]:
    p = tmp_path / "broken.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    assert isinstance(ei.value, ValueError)
    lines = str(ei.value).splitlines()
    assert all(line.startswith(f"{p}: ") for line in lines), lines
    return [line.split(": ", 1)[1] for line in lines]


def test_broken_scenario_names_each_field(tmp_path: Path) -> None:
    probs = _problems(tmp_path, BROKEN)

    def one(prefix: str) -> str:
        hits = [x for x in probs if x.startswith(prefix)]
        assert len(hits) == 1, (prefix, probs)
        return hits[0]

    assert "unknown key" in one("colour")
    assert "triangle" in one("formation.template")
    assert "unknown key" in one("start.altitude")
    assert "400" in one("start.heading_deg")
    assert "at least one leg" in one("leader.legs")
    assert "meteor" in one("faults[0].kind")
    assert len(probs) == 6, probs


@pytest.mark.parametrize(("text", "field"), [
    ('[formation]\ntemplate = "v"\n', "leader.legs"),
    ('[leader]\nlegs = [{heading_deg = 10, duration_s = 5}]\n', "formation: give exactly one"),
    ('[formation]\ntemplate = "v"\nfile = "x.json"\n[leader]\nlegs = [{heading_deg = 1, '
     'duration_s = 5}]\n', "formation: give exactly one"),
    ('[formation]\nfile = "nowhere.json"\n[leader]\nlegs = [{heading_deg = 1, '
     'duration_s = 5}]\n', "formation.file"),
    ('[formation]\ntemplate = "v"\ncount = 40\n[leader]\nlegs = [{heading_deg = 1, '
     'duration_s = 5}]\n', "formation.count"),
    ('[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1}]\n',
     "leader.legs[0].duration_s: required"),
    ('[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = "north", '
     'duration_s = 5, yaw = 1}]\n', "leader.legs[0].heading_deg"),
    ('[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1, duration_s = 5, '
     'yaw = 1}]\n', "leader.legs[0].yaw: unknown key"),
    ('fdm = "xplane"\n[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1, '
     'duration_s = 5}]\n', "fdm"),
    ('algorithm = "magic"\n[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1, '
     'duration_s = 5}]\n', "algorithm"),
    ('[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1, duration_s = 5}]\n'
     '[link]\nloss = 1.5\n', "link.loss"),
    ('[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1, duration_s = 5}]\n'
     '[[faults]]\nkind = "blackout"\n', "faults[0].at_s: required"),
    ('[formation]\ntemplate = "v"\n[leader]\nturn_rate_deg_s = "fast"\n'
     'legs = [{heading_deg = 1, duration_s = 5}]\n', "leader.turn_rate_deg_s"),
    ('[formation]\ntemplate = "v"\n[leader]\nturn_rate_deg_s = 0\n'
     'legs = [{heading_deg = 1, duration_s = 5}]\n', "leader.turn_rate_deg_s"),
])
def test_each_bad_field_is_named(tmp_path: Path, text: str, field: str) -> None:
    probs = _problems(tmp_path, text)
    assert any(x.startswith(field) for x in probs), probs


def test_toml_syntax_error_is_a_scenario_error(tmp_path: Path) -> None:
    p = tmp_path / "syntax.toml"
    p.write_text("[formation\n")
    with pytest.raises(ScenarioError, match="TOML syntax error") as ei:
        load_scenario(p)
    assert str(p) in str(ei.value)


def test_unknown_scenario_name_lists_the_shipped_ones() -> None:
    with pytest.raises(ScenarioError, match="v3"):
        resolve_scenario("no-such-scenario")


def test_a_good_scenario_loads(tmp_path: Path) -> None:
    p = tmp_path / "ok.toml"
    p.write_text('duration_s = 30\nseed = 7\n[formation]\ntemplate = "line_astern"\ncount = 4\n'
                 '[leader]\nlegs = [{heading_deg = 90, duration_s = 30, climb_rate = 1.0, '
                 'speed = 22}]\n[[faults]]\nkind = "blackout"\nat_s = 5\nuntil_s = 8\n')
    sc = load_scenario(p)
    assert sc.name == "ok" and sc.duration_s == 30.0 and sc.seed == 7 and sc.count == 4
    assert sc.formation_kind == "line_astern" and sc.formation_file is None
    assert sc.legs[0].speed == 22.0 and sc.legs[0].climb_rate == 1.0
    assert sc.faults[0].kind == "blackout" and sc.faults[0].until_s == 8.0
    assert sc.with_(fdm="pointmass").fdm == "pointmass" and sc.fdm == "jsbsim"


SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))


def test_there_are_shipped_scenarios() -> None:
    assert "v3" in {p.stem for p in SHIPPED}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scenarios_load(path: Path) -> None:
    sc = load_scenario(path)
    assert sc.legs and sc.duration_s > 0
    assert load_scenario(path.stem) == sc  # by name too


_LEGS = '[formation]\ntemplate = "v"\n[leader]\nlegs = [{heading_deg = 1, duration_s = 5}]\n'


def test_faults_not_a_list_is_named(tmp_path: Path) -> None:
    probs = _problems(tmp_path, "faults = 3\n" + _LEGS)
    assert any(x.startswith("faults") for x in probs), probs


def test_fault_aircraft_must_be_an_integer(tmp_path: Path) -> None:
    probs = _problems(tmp_path, _LEGS + '[[faults]]\nkind = "gps_noise"\nat_s = 1\n'
                      'value = 5\naircraft = "2"\n')
    assert any(x.startswith("faults[0].aircraft") for x in probs), probs


@pytest.mark.parametrize(("value", "expect"), [
    (None, "formation"), ('"autopilot"', "autopilot"), ("7.5", 7.5)])
def test_leader_turn_pacing(tmp_path: Path, value: str | None, expect: object) -> None:
    line = f"turn_rate_deg_s = {value}\n" if value else ""
    p = tmp_path / "s.toml"
    p.write_text('[formation]\ntemplate = "v"\n[leader]\n' + line
                 + 'legs = [{heading_deg = 1, duration_s = 5}]\n')
    sc = load_scenario(p)
    assert sc.leader_turn == expect
    from hil.bench import build_formation, leader_turn_rate
    from supervisor.model import AircraftLimits

    w = leader_turn_rate(sc, build_formation(sc), AircraftLimits())
    if expect == "autopilot":
        assert w is None
    elif expect == "formation":
        assert w is not None and 0.0 < w < AircraftLimits().max_turn_rate(sc.speed)
    else:
        assert w == pytest.approx(math.radians(7.5))
