"""The whole mission on the bench: a scenario's ``[mission]`` flown by the leader's
supervisor navigation over the CAN path, and the mission metrics (coverage, time to cover,
geofence breaches, mode sequences) on hand-made tracks and on one short flight."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from shapely.geometry import Polygon

from hil.bench import Bench, BenchResult, Sample
from hil.metrics import compute_metrics
from hil.mission_metrics import (
    coverage,
    fence_breaches,
    imaging_runs,
    min_separation,
    mode_sequence,
    time_to_cover,
)
from hil.scenario import SCENARIO_DIR, OperatorEvent, load_scenario
from supervisor.errors import ScenarioError
from supervisor.navigation.geofence import Geofence

AREA = Polygon([(0, 0), (400, 0), (400, 100), (0, 100)])


def track(y: float, x0: float, x1: float, t0: float = 0.0, v: float = 20.0,
          course: float = math.pi / 2, aircraft: int = 0, mode: str = "navigation",
          turn_rate: float = 0.0) -> list[Sample]:
    """Samples every 0.1 s of a straight track along +x at ``y`` (course rate
    ``turn_rate`` recorded, not flown: what the bank filter sees)."""
    out = []
    n = round((x1 - x0) / v / 0.1)
    for k in range(n + 1):
        out.append(Sample(t0 + 0.1 * k, aircraft, x0 + v * 0.1 * k, y, 0.0,
                          course + turn_rate * 0.1 * k, v, mode, "navigation"))
    return out


def test_coverage_of_two_adjacent_swaths() -> None:
    by = {0: track(25.0, -50, 450), 1: track(75.0, -50, 450, aircraft=1)}
    assert coverage(by, AREA, 50.0) == pytest.approx(1.0)
    assert coverage(by, AREA, 30.0) == pytest.approx(0.6)  # two 30 m strips of 100 m
    # time to cover: the tracks reach x = 400 (98 % of it at x = 392) at t = 22.1 s
    t = time_to_cover(by, AREA, 50.0)
    assert t is not None and 21.0 <= t <= 23.0


def test_a_banked_aircraft_images_nothing() -> None:
    turning = track(50.0, -50, 450, turn_rate=0.3)  # 0.3 rad/s at 20 m/s: 31 deg of bank
    assert imaging_runs(turning) == []
    assert coverage({0: turning}, AREA, 100.0) == 0.0
    assert time_to_cover({0: turning}, AREA, 100.0) is None


def test_mode_sequence_fence_breaches_and_separation() -> None:
    ss = (track(50, 0, 100, mode="navigation") + track(50, 100, 200, t0=5.0, mode="failsafe")
          + track(50, 200, 210, t0=10.0, mode="navigation"))  # 0.5 s flicker: left out
    ss.sort(key=lambda s: s.t)
    assert mode_sequence(ss) == ["navigation", "failsafe"]
    fence = Geofence(((0.0, 0.0), (150.0, 0.0), (150.0, 100.0), (0.0, 100.0)))
    n, outside = fence_breaches(ss, fence)
    assert n == 1 and outside == pytest.approx(3.0, abs=0.2)
    by = {0: track(0.0, 0, 100), 1: track(12.0, 0, 100, aircraft=1)}
    assert min_separation(by) == pytest.approx(12.0)


def test_mission_table_is_checked(tmp_path: Path) -> None:
    text = (SCENARIO_DIR / "survey_v3_strip.toml").read_text()
    bad = tmp_path / "s.toml"
    bad.write_text(text.replace('file = "missions/survey_v3_strip.toml"',
                                'file = "missions/nope.toml"'))
    with pytest.raises(ScenarioError, match=r"mission\.file: .*nope\.toml does not exist"):
        load_scenario(bad)
    bad.write_text(text.replace("swath_m = 40.0\n", ""))
    with pytest.raises(ScenarioError, match="area and swath_m together"):
        load_scenario(bad)


@pytest.fixture(scope="module")
def strip_flight() -> tuple[BenchResult, dict]:
    sc = load_scenario("survey_v3_strip")
    with Bench(sc) as bench:
        res = bench.run()
    return res, compute_metrics(res)


@pytest.mark.slow
def test_leader_flies_the_survey_through_its_navigation(strip_flight) -> None:
    res, m = strip_flight
    mm = m["mission"]
    assert mm["coverage_percent"] >= 98.0
    assert mm["time_to_cover_s"] is not None
    assert mm["aircraft"]["1"]["modes"][0] == "navigation"
    assert all(a["geofence_breaches"] == 0 for a in mm["aircraft"].values())
    for name in ("2", "3"):
        assert "maintain" in mm["aircraft"][name]["modes"]
    assert mm["min_separation_while_covering_m"] >= res.scenario.personal_space


@pytest.fixture(scope="module")
def reform_flight() -> dict:
    """V -> line astern -> V, agent off/on for aircraft 2, return home: a shortened
    ``reform_v3`` timeline."""
    sc = load_scenario("reform_v3")
    ops = (OperatorEvent(30.0, "change-formation", "line_astern"),
           OperatorEvent(75.0, "change-formation", "v"),
           OperatorEvent(110.0, "agent-off", aircraft=2),
           OperatorEvent(120.0, "agent-on", aircraft=2),
           OperatorEvent(132.0, "return-home"))
    sc = sc.with_(duration_s=145.0, join_s=25.0, operator=ops)
    with Bench(sc) as bench:
        return compute_metrics(bench.run())


@pytest.mark.slow
def test_formation_changes_reform_within_60_s(reform_flight: dict) -> None:
    mm = reform_flight["mission"]
    assert [r["formation"] for r in mm["reform"]] == ["line_astern", "v"]
    for r in mm["reform"]:
        assert r["reform_s"] is not None and r["reform_s"] <= 60.0
    assert reform_flight["min_separation_after_join_m"] >= 15.0  # the personal space


@pytest.mark.slow
def test_agent_off_and_return_home_mode_sequences(reform_flight: dict) -> None:
    per = reform_flight["mission"]["aircraft"]
    off = per["3"]["modes"]  # aircraft id 2
    i = off.index("unattended", 1)  # agent off: the supervisor stops commanding
    assert "maintain" in off[:i] and "maintain" in off[i:]
    assert all(a["modes"][-1] == "failsafe" for a in per.values())  # return home


@pytest.fixture(scope="module")
def fence_flight() -> dict:
    with Bench(load_scenario("fence_v3")) as bench:
        return compute_metrics(bench.run())


@pytest.mark.slow
def test_predicted_geofence_breach_returns_home_before_leaving(fence_flight: dict) -> None:
    lead = fence_flight["mission"]["aircraft"]["1"]
    assert lead["modes"] == ["navigation", "failsafe"]
    assert lead["geofence_breaches"] == 0


@pytest.mark.slow
def test_return_home_keeps_the_personal_space(fence_flight: dict) -> None:
    """Each aircraft returns home on its own; on the way, a peer in personal space gives
    collision avoidance the lead (rule personal-space-on-the-way-home). Without it two
    followers came to 5.5 m (emergency space 5 m)."""
    assert fence_flight["min_separation_after_join_m"] >= 15.0
    modes = fence_flight["mission"]["aircraft"]["3"]["modes"]
    assert "failsafe" in modes
