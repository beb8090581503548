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
    from hil.bench import build_formation, leg_turn_limits
    from supervisor.model import AircraftLimits

    (w,) = leg_turn_limits(sc, build_formation(sc), AircraftLimits())
    if expect == "autopilot":
        assert w is None
    elif expect == "formation":
        assert w is not None and 0.0 < w < AircraftLimits().max_turn_rate(sc.speed)
    else:
        assert w == pytest.approx(math.radians(7.5))


# -- weather, legs, autopilot and GPS faults ---------------------------------------------

_V = '[formation]\ntemplate = "v"\n'
_LEG1 = '[leader]\nlegs = [{heading_deg = 1, duration_s = 5}]\n'


def _load(tmp_path: Path, text: str):  # -> Scenario
    p = tmp_path / "s.toml"
    p.write_text(text)
    return load_scenario(p)


def test_wind_from_direction_and_speed(tmp_path: Path) -> None:
    sc = _load(tmp_path, _V + _LEG1 + "[wind]\nfrom_deg = 270\nspeed = 8\n")
    north, east, _down = sc.wind_ned
    assert north == pytest.approx(0.0, abs=1e-9) and east == pytest.approx(8.0)  # a westerly
    sc = _load(tmp_path, _V + _LEG1 + "[wind]\nfrom_deg = 0\nspeed = 5\n")
    assert sc.wind_ned[0] == pytest.approx(-5.0)  # from the north: the air moves south


def test_wind_changes_and_gusts_load(tmp_path: Path) -> None:
    sc = _load(tmp_path, _V + _LEG1 + "[wind]\nnorth = 2\ngust_speed = 3\ngust_period_s = 4\n"
               "[[wind.changes]]\nat_s = 10\nfrom_deg = 90\nspeed = 6\n"
               "[[wind.changes]]\nat_s = 50\nnorth = 1\neast = 1\nramp_s = 0\n")
    assert len(sc.wind_changes) == 2
    assert sc.wind_changes[0].east == pytest.approx(-6.0) and sc.wind_changes[0].ramp_s == 10.0
    assert sc.wind_changes[1].ramp_s == 0.0
    assert sc.gust_speed == 3.0 and sc.gust_period_s == 4.0


def test_leg_altitude_turn_and_turn_deg_load(tmp_path: Path) -> None:
    sc = _load(tmp_path, _V + '[start]\nheading_deg = 90\n[leader]\nlegs = [\n'
               '{heading_deg = 90, duration_s = 5, altitude = 50},\n'
               '{heading_deg = 80, duration_s = 5, turn = "right"},\n'
               '{turn_deg = -360, duration_s = 5},\n{turn_deg = 270, duration_s = 5}]\n')
    a, b, c, d = sc.legs
    assert a.altitude == 50.0 and a.climb_rate == 0.0
    assert b.turn == "right"
    assert c.turn_deg == -360.0 and c.heading_deg == pytest.approx(80.0)
    assert d.turn_deg == 270.0 and d.heading_deg == pytest.approx(350.0)


def test_autopilot_section_loads_with_defaults(tmp_path: Path) -> None:
    sc = _load(tmp_path, _V + _LEG1)
    assert sc.autopilot.command_timeout_s == 1.0 and sc.autopilot.on_timeout == "own_plan"
    assert sc.autopilot.loiter_radius_m == 150.0
    sc = _load(tmp_path, _V + _LEG1 + '[autopilot]\ncommand_timeout_s = 3\non_timeout = '
               '"continue"\nloiter_radius_m = 200\n[[autopilot.aircraft]]\nid = 2\n'
               'on_timeout = "loiter"\n')
    assert sc.autopilot.on_timeout_for(2) == "loiter"
    assert sc.autopilot.on_timeout_for(1) == "continue"
    assert sc.autopilot.command_timeout_s == 3.0 and sc.autopilot.loiter_radius_m == 200.0


def test_gps_error_and_leader_lost_until_load(tmp_path: Path) -> None:
    sc = _load(tmp_path, _V + _LEG1 + '[[faults]]\nkind = "gps_error"\nat_s = 5\nbias_m = 8\n'
               'random_walk = 0.5\nnoise = 1\naircraft = 1\n'
               '[[faults]]\nkind = "gps_error"\nat_s = 5\nbias_north_m = 3\n'
               '[[faults]]\nkind = "leader_lost"\nat_s = 10\nuntil_s = 20\n')
    f = sc.faults[0]
    assert (f.bias_m, f.random_walk, f.noise, f.aircraft) == (8.0, 0.5, 1.0, 1)
    assert sc.faults[1].bias_north_m == 3.0 and sc.faults[1].bias_east_m is None
    assert sc.faults[2].until_s == 20.0


@pytest.mark.parametrize(("text", "field"), [
    # wind: bad type, out of range, conflicting keys
    ('[wind]\nfrom_deg = "west"\nspeed = 3\n', "wind.from_deg: must be a finite number"),
    ("[wind]\nfrom_deg = 400\nspeed = 3\n", "wind.from_deg: 400"),
    ("[wind]\nfrom_deg = 90\nspeed = 60\n", "wind.speed: 60"),
    ("[wind]\nfrom_deg = 90\n", "wind.speed: required"),
    ("[wind]\nnorth = 3\nfrom_deg = 90\nspeed = 3\n", "wind.from_deg: give north/east or"),
    ("[wind]\nchanges = 3\n", "wind.changes: must be an array"),
    ("[[wind.changes]]\nnorth = 3\n", "wind.changes[0].at_s: required"),
    ("[[wind.changes]]\nat_s = 5\n", "wind.changes[0]: give north/east"),
    ('[[wind.changes]]\nat_s = 5\nnorth = "x"\n', "wind.changes[0].north: must be"),
    ("[[wind.changes]]\nat_s = 5\nnorth = 1\nramp_s = -1\n", "wind.changes[0].ramp_s: -1"),
    ("[[wind.changes]]\nat_s = 5\nnorth = 1\neast = 1\nfrom_deg = 3\n",
     "wind.changes[0].from_deg: give"),
    ("[[wind.changes]]\nat_s = 5\nnorth = 1\n[[wind.changes]]\nat_s = 5\nnorth = 2\n",
     "wind.changes[1].at_s: 5 is not after"),
    ("[[wind.changes]]\nat_s = 5\nnorth = 1\nyaw = 2\n", "wind.changes[0].yaw: unknown key"),
    ("[wind]\ngust_speed = -1\n", "wind.gust_speed: -1"),
    ('[wind]\ngust_speed = "big"\n', "wind.gust_speed: must be"),
    ("[wind]\ngust_speed = 2\ngust_period_s = 0\n", "wind.gust_period_s: 0"),
    ("[wind]\ngust_period_s = 3\n", "wind.gust_period_s: needs gust_speed"),
    # autopilot
    ('[autopilot]\non_timeout = "land"\n', "autopilot.on_timeout: 'land'"),
    ('[autopilot]\ncommand_timeout_s = "1"\n', "autopilot.command_timeout_s: must be"),
    ("[autopilot]\ncommand_timeout_s = 0\n", "autopilot.command_timeout_s: 0"),
    ("[autopilot]\nloiter_radius_m = 5\n", "autopilot.loiter_radius_m: 5"),
    ("[autopilot]\nhover = 1\n", "autopilot.hover: unknown key"),
    ("[autopilot]\naircraft = 1\n", "autopilot.aircraft: must be an array"),
    ('[[autopilot.aircraft]]\nid = "2"\non_timeout = "loiter"\n',
     "autopilot.aircraft[0].id: must be an integer"),
    ("[[autopilot.aircraft]]\nid = 2\n", "autopilot.aircraft[0].on_timeout: required"),
    ('[[autopilot.aircraft]]\nid = 2\non_timeout = "x"\n', "autopilot.aircraft[0].on_timeout"),
    ('[[autopilot.aircraft]]\nid = 2\non_timeout = "loiter"\n[[autopilot.aircraft]]\nid = 2\n'
     'on_timeout = "continue"\n', "autopilot.aircraft[1].id: aircraft 2 is given twice"),
    # GPS error and interval faults
    ('[[faults]]\nkind = "gps_error"\nat_s = 1\n', "faults[0]: a gps_error needs"),
    ('[[faults]]\nkind = "gps_error"\nat_s = 1\nbias_m = -2\n', "faults[0].bias_m: -2"),
    ('[[faults]]\nkind = "gps_error"\nat_s = 1\nbias_m = "2"\n', "faults[0].bias_m: must be"),
    ('[[faults]]\nkind = "gps_error"\nat_s = 1\nbias_m = 2\nbias_east_m = 1\n',
     "faults[0].bias_m: give bias_m or"),
    ('[[faults]]\nkind = "gps_error"\nat_s = 1\nrandom_walk = 500\n',
     "faults[0].random_walk: 500"),
    ('[[faults]]\nkind = "gps_error"\nat_s = 1\nnoise = -1\n', "faults[0].noise: -1"),
    ('[[faults]]\nkind = "blackout"\nat_s = 1\nnoise = 1\n',
     'faults[0].noise: not a key of kind = "blackout"'),
    # every kind honours its keys or refuses them
    ('[[faults]]\nkind = "kill_supervisor"\nat_s = 1\n',
     'faults[0].aircraft: required for kind = "kill_supervisor"'),
    ('[[faults]]\nkind = "blackout"\nat_s = 1\naircraft = 1\n',
     'faults[0].aircraft: not a key of kind = "blackout"'),
    ('[[faults]]\nkind = "leader_lost"\nat_s = 1\nvalue = 3\n',
     'faults[0].value: not a key of kind = "leader_lost"'),
    ('[[faults]]\nkind = "gps_noise"\nat_s = 1\n', 'faults[0].value: required'),
    ('[[faults]]\nkind = "battery_drain"\nat_s = 1\nvalue = 0\n',
     "faults[0].value: must be > 0"),
    ('[[faults]]\nkind = "gps_fix_loss"\nat_s = 1\nvalue = 1\n',
     'faults[0].value: not a key of kind = "gps_fix_loss"'),
    ('[[faults]]\nkind = "leader_lost"\nat_s = 10\nuntil_s = 5\n',
     "faults[0].until_s: 5 is not after"),
])
def test_each_bad_weather_autopilot_or_fault_value_is_named(tmp_path: Path, text: str,
                                                           field: str) -> None:
    probs = _problems(tmp_path, _V + _LEG1 + text)
    assert any(x.startswith(field) for x in probs), probs


@pytest.mark.parametrize(("leg", "field"), [
    ("{heading_deg = 1, duration_s = 5, altitude = 50, climb_rate = 1}",
     "leader.legs[0].altitude: give climb_rate or altitude"),
    ('{heading_deg = 1, duration_s = 5, altitude = "high"}', "leader.legs[0].altitude: must"),
    ("{heading_deg = 1, duration_s = 5, altitude = 9000}", "leader.legs[0].altitude: 9000"),
    ('{heading_deg = 1, duration_s = 5, turn = "up"}', "leader.legs[0].turn: 'up'"),
    ("{heading_deg = 1, duration_s = 5, turn = 1}", "leader.legs[0].turn: 1"),
    ("{heading_deg = 1, turn_deg = 90, duration_s = 5}",
     "leader.legs[0].turn_deg: give heading_deg or turn_deg"),
    ('{turn_deg = 90, turn = "left", duration_s = 5}', "leader.legs[0].turn: turn_deg is"),
    ('{turn_deg = "x", duration_s = 5}', "leader.legs[0].turn_deg: must be"),
    ("{turn_deg = 4000, duration_s = 5}", "leader.legs[0].turn_deg: 4000"),
])
def test_each_bad_leg_value_is_named(tmp_path: Path, leg: str, field: str) -> None:
    probs = _problems(tmp_path, _V + f"[leader]\nlegs = [{leg}]\n")
    assert any(x.startswith(field) for x in probs), probs


@pytest.mark.parametrize("speed", [18.0, 25.0, 27.0])
def test_a_leg_near_the_ends_of_the_speed_range_turns_at_its_own_limit(
        tmp_path: Path, speed: float) -> None:
    import math

    from hil.bench import build_formation, leg_turn_limits
    from supervisor.model import AircraftLimits

    sc = _load(tmp_path, _V + "[leader]\nlegs = [{heading_deg = 45, duration_s = 20},"
               f" {{heading_deg = 135, duration_s = 20, speed = {speed}}}]\n")
    rates = leg_turn_limits(sc, build_formation(sc), AircraftLimits())
    assert rates[1] is not None and 0.0 < rates[1] < rates[0]  # slower than at 20 m/s
    assert math.degrees(rates[1]) > 0.3


@pytest.mark.parametrize("speed", [12.0, 15.0, 28.0, 32.0])
def test_a_leg_the_formation_cannot_turn_at_is_refused_at_load(tmp_path: Path,
                                                               speed: float) -> None:
    probs = _problems(tmp_path, _V + "[leader]\nlegs = [{heading_deg = 45, duration_s = 20},"
                      f" {{heading_deg = 135, duration_s = 20, speed = {speed}}}]\n")
    assert len(probs) == 1, probs
    assert probs[0].startswith("leader.legs[1].speed: at ")
    assert "cannot turn" in probs[0] and "it can turn at" in probs[0]


def test_a_slow_leg_is_fine_when_the_turns_are_not_formation_paced(tmp_path: Path) -> None:
    sc = _load(tmp_path, _V + '[leader]\nturn_rate_deg_s = "autopilot"\nlegs = [{heading_deg '
               '= 45, duration_s = 20, speed = 18}]\n')
    assert sc.legs[0].speed == 18.0


def test_a_formation_the_bench_cannot_fly_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "f.json"
    f.write_text('{"name": "bad", "drones": []}')
    probs = _problems(tmp_path, f'[formation]\nfile = "{f}"\n' + _LEG1)
    assert len(probs) == 1 and probs[0].startswith("formation.file: "), probs


def test_turbulence_model_is_field_by_default_and_checked(tmp_path: Path) -> None:
    base = ('name = "t"\n[formation]\ntemplate = "v"\ncount = 3\n'
            '[leader]\nlegs = [{ heading_deg = 0.0, duration_s = 60.0 }]\n')
    p = tmp_path / "t.toml"
    p.write_text(base + "[wind]\nspeed = 8\nfrom_deg = 270\nturbulence = 1\n")
    assert load_scenario(p).turbulence_model == "field"
    p.write_text(base + '[wind]\nturbulence = 1\nturbulence_model = "jsbsim"\n')
    assert load_scenario(p).turbulence_model == "jsbsim"
    probs = _problems(tmp_path, base + '[wind]\nturbulence_model = "dryden"\n')
    assert probs == ["wind.turbulence_model: 'dryden' is not one of field, jsbsim"]
