"""Virtual-leader formations fly: every aircraft computes the same virtual leader from the
shared mission and GPS time and takes its slot relative to it (supervisor and bench)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import pytest

from hil.bench import GPS_EPOCH_MS, VIRTUAL_ID, Bench, leader_mission
from hil.metrics import compute_metrics
from hil.scenario import Leg, load_scenario
from supervisor.cli.main import main
from supervisor.errors import ScenarioError
from supervisor.formation.spec import load_formation
from supervisor.formation.virtual import make_virtual_leader
from supervisor.model import AircraftLimits

DATA = Path(__file__).resolve().parents[1] / "supervisor" / "data"


def _short(**changes: Any) -> Any:
    """v3_virtual on point masses: 15 s straight, a 90 deg turn, 40 s after it (the
    comparison with a real leader's V, 240 s of JSBSim each, is
    ``benchmarks/bench_virtual_leader.py``)."""
    base: dict[str, Any] = {"fdm": "pointmass", "duration_s": 55.0, "join_s": 10.0,
                            "start_error_m": 10.0,
                            "legs": (Leg(45.0, 15.0), Leg(135.0, 40.0))}
    return load_scenario("v3_virtual").with_(**{**base, **changes})


def test_a_virtual_v_flies_every_aircraft_a_follower_of_the_same_point() -> None:
    sc = _short()
    with Bench(sc) as bench:
        samples: list[Any] = []
        agree = []
        for k in range(bench.steps + 1):
            bench.step(k, samples)
            if k % 50 == 0 and k > 0:
                ref = bench.reference
                assert ref is not None
                truth = ref.state_at(GPS_EPOCH_MS / 1000.0 + bench.t)
                for sup in bench.supervisors.values():
                    mine = sup._virtual_now(bench.t)  # computed on board, from GPS time
                    assert mine is not None
                    agree.append(math.hypot(mine.x - truth.x, mine.y - truth.y))
        roles = {i: s.role for i, s in bench.supervisors.items()}
        res = bench.result(samples, 0.0)
    assert roles == {0: "follower", 1: "follower", 2: "follower"}
    assert max(agree) < 0.05  # the same point (GPS times are whole milliseconds)
    m = compute_metrics(res)
    assert set(m["aircraft"]) == {"1", "2", "3"}  # the virtual leader is no aircraft
    for name, a in m["aircraft"].items():
        assert a["role"] == "follower", name
        assert a["formation_losses"] == 0, name
        assert a["slot_error_rms"]["total"] < 5.0, (name, a["slot_error_rms"])
        assert a["phases"]["turn"]["samples"] > 0
    assert m["min_separation_m"] > sc.personal_space
    # the flight really followed the route's turn: the virtual leader's course went 45 -> 135
    vl = [s for s in res.samples if s.aircraft == VIRTUAL_ID]
    assert math.degrees(vl[0].course) == pytest.approx(45.0)
    assert math.degrees(vl[-1].course) == pytest.approx(135.0)


def test_a_turn_the_long_way_is_refused_for_a_virtual_leader() -> None:
    with pytest.raises(ScenarioError, match=r"leader\.legs\[1\]: a virtual leader turns"):
        leader_mission(_short(legs=(Leg(45.0, 20.0), Leg(135.0, 50.0, turn="left"))))


def test_the_virtual_leader_turns_at_the_formations_rate() -> None:
    from supervisor.formation.turns import leader_turn_limit

    sc = _short()
    v3 = load_formation(DATA / "formations" / "v_3.json")
    virtual = v3.with_virtual_leader()
    mission = leader_mission(sc)
    vl = make_virtual_leader(mission, virtual, AircraftLimits(), mission.frame())
    w = leader_turn_limit(v3, AircraftLimits(), sc.speed)
    assert w is not None and vl.turn_radius == pytest.approx(sc.speed / w)


def _check_virtual(tmp_path: Path, mission_extra: str) -> int:
    v3 = load_formation(DATA / "formations" / "v_3.json").with_virtual_leader()
    (tmp_path / "f.json").write_text(v3.to_json())
    shutil.copy(DATA / "missions" / "field_box.toml", tmp_path / "m.toml")
    if mission_extra:
        text = (tmp_path / "m.toml").read_text()
        (tmp_path / "m.toml").write_text(mission_extra + "\n" + text)
    cfg = tmp_path / "s.toml"
    cfg.write_text('[aircraft]\nname = "2"\nid = 1\n[can]\ninterface = "virtual"\n'
                   '[formation]\nfile = "f.json"\n[mission]\nfile = "m.toml"\n')
    return main(["check", "--config", str(cfg)])


def test_check_wants_the_missions_start_time_for_a_virtual_leader(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = _check_virtual(tmp_path, "")
    err = capsys.readouterr().err
    assert code == 2 and "start_time_gps_s: formation v_3_virtual has a virtual leader" in err
    code = _check_virtual(tmp_path, "start_time_gps_s = 345600.0")
    assert code == 0, capsys.readouterr().err


def test_a_virtual_formation_round_trips_and_keeps_its_places() -> None:
    v3 = load_formation(DATA / "formations" / "v_3.json")
    virtual = v3.with_virtual_leader()
    assert not virtual.has_leader and virtual.leader() is None
    assert json.loads(virtual.to_json())["has_leader"] is False
    for d in v3.drones:
        assert virtual.position(d.name) == pytest.approx(v3.position(d.name))
    assert virtual.with_virtual_leader() is virtual

