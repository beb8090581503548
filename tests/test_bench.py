"""The lock-step bench: flies the shipped v3 scenario, deterministic, with readable outputs."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
from pathlib import Path

import can
import cantools
import pytest

from hil.bench import Bench, BenchResult
from hil.cli.main import main
from hil.metrics import compute_metrics
from hil.scenario import load_scenario

DBC = Path(__file__).resolve().parents[1] / "can_dbc" / "uav_formation.dbc"


def _fly(**changes: object) -> BenchResult:
    with Bench(load_scenario("v3").with_(**changes)) as bench:
        return bench.run()


@pytest.fixture(scope="module")
def pointmass_run() -> BenchResult:
    return _fly(fdm="pointmass", duration_s=60.0)


def _check_metrics(res: BenchResult, m: dict) -> None:
    sc = res.scenario
    followers = {n: a for n, a in m["aircraft"].items() if a["role"] == "follower"}
    leaders = [n for n, a in m["aircraft"].items() if a["role"] == "leader"]
    assert len(followers) == 2 and len(leaders) == 1
    for name, a in followers.items():
        for k in ("along", "cross", "up", "total"):
            assert math.isfinite(a["slot_error_rms"][k]), (name, a)
        assert a["slot_error_rms"]["total"] < m["loss_threshold_m"], (name, a)
        assert sum(a["mode_percent"].values()) == pytest.approx(100.0, abs=0.1)
    assert m["min_separation_m"] > sc.emergency_space
    assert m["emergency_space_m"] == sc.emergency_space
    steps = round(sc.duration_s / 0.1) + 1
    for i in res.names:
        assert sum(1 for s in res.samples if s.aircraft == i) == steps


def test_pointmass_v3_flies_in_formation(pointmass_run: BenchResult) -> None:
    res = pointmass_run
    assert set(res.names) == {0, 1, 2} and res.leader_id in res.names
    _check_metrics(res, compute_metrics(res))
    # judge the second half too, not only the single sample at the end of the join phase
    later = dataclasses.replace(res, scenario=res.scenario.with_(join_s=30.0))
    m = compute_metrics(later)
    _check_metrics(later, m)
    for a in m["aircraft"].values():
        if a["role"] == "follower":
            assert a["formation_losses"] == 0
            assert a["mode_percent"]["maintain"] > 50.0


def test_bench_is_deterministic(pointmass_run: BenchResult) -> None:
    again = _fly(fdm="pointmass", duration_s=60.0)
    assert len(again.samples) == len(pointmass_run.samples)
    # repr: NaN slot errors (the leader) must compare equal too
    assert [repr(dataclasses.astuple(s)) for s in again.samples] == \
        [repr(dataclasses.astuple(s)) for s in pointmass_run.samples]
    assert again.radio == pointmass_run.radio


def test_jsbsim_run_of_30_s() -> None:
    res = _fly(fdm="jsbsim", duration_s=30.0, join_s=20.0)
    _check_metrics(res, compute_metrics(res))
    leader = [s for s in res.samples if s.aircraft == res.leader_id]
    assert leader[-1].speed > 10.0  # still flying
    moved = math.hypot(leader[-1].x - leader[0].x, leader[-1].y - leader[0].y)
    assert moved > 300.0


def test_hil_bench_fly_writes_readable_outputs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["fly", "v3", "--fdm", "pointmass", "--duration", "40", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "minimum separation" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "v3" and metrics["duration_s"] == 40.0
    assert metrics["min_separation_m"] > metrics["emergency_space_m"]
    with (out / "trajectories.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 401
    assert {r["name"] for r in rows} == set(metrics["aircraft"])
    assert {(r["name"], r["leader"], r["role"]) for r in rows} == {
        ("1", "1", "leader"), ("2", "1", "follower"), ("3", "1", "follower")}
    db = cantools.database.load_file(str(DBC))
    assert isinstance(db, cantools.database.can.Database)
    logs = sorted(out.glob("can-*.log"))
    assert len(logs) == 3
    for log in logs:
        names: set[str] = set()
        n = 0
        for msg in can.LogReader(log):
            decoded = db.decode_message(msg.arbitration_id, bytes(msg.data))
            assert decoded
            names.add(db.get_message_by_frame_id(msg.arbitration_id).name)
            n += 1
        assert n > 100, log
        assert {"AP_Position", "AP_Kinematics", "AP_Attitude", "AP_Status",
                "SUP_Command"} <= names, (log, names)
        assert any(x.startswith("RADIO_PeerMotion") for x in names), names
    for png in ("ground_tracks.png", "slot_error.png", "modes.png"):
        p = out / png
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hil_bench_fly_unknown_scenario_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "no-such-scenario", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no-such-scenario" in err and "Traceback" not in err


def test_hil_bench_compare_flies_both_algorithms(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cmp"
    assert main(["compare", "v3", "--fdm", "pointmass", "--duration", "20", "--no-plots",
                 "--out", str(out)]) == 0
    table = capsys.readouterr().out
    assert "thesis" in table and "predictive" in table and "RMS total" in table
    both = json.loads((out / "compare.json").read_text())
    assert both["thesis"]["algorithm"] == "thesis"
    assert both["predictive"]["algorithm"] == "predictive"
    for algo in ("thesis", "predictive"):
        assert (out / algo / "metrics.json").is_file()
        assert len(list((out / algo).glob("can-*.log"))) == 3
        assert not list((out / algo).glob("*.png"))


def test_turn_phase_follows_the_leaders_course() -> None:
    from hil.bench import Sample
    from hil.metrics import TURN_SETTLE_S, turn_times

    course = [0.0] * 100 + [math.radians(5.0 * k * 0.1) for k in range(1, 181)] + \
        [math.radians(90.0)] * 400
    samples = [Sample(0.1 * k, 0, 0.0, 0.0, 0.0, c, 20.0, "navigation", "navigation")
               for k, c in enumerate(course)]
    samples.append(Sample(15.0, 1, 0.0, 0.0, 0.0, 0.0, 20.0, "maintain", "formation"))
    turning = turn_times(samples, 0)
    # the course rate is smoothed over TURN_SMOOTH_S (10 s): the window opens when 3 s of
    # the 5 deg/s turn are inside it (threshold 30 % of the peak), 2 s before the turn
    assert min(turning) == pytest.approx(8.0, abs=0.5)
    assert max(turning) == pytest.approx(30.0 + TURN_SETTLE_S, abs=0.5)
    assert 7.0 not in turning and 50.0 not in turning


def test_metrics_split_straight_and_turn() -> None:
    """A leader turning from 10 s to 28 s and a follower 1 m off its slot in straight flight
    and 5 m off in the leader's turns: each phase is the RMS of its own samples (the test
    used to assert that one of the two is no larger than the total, which any two numbers
    and their mean satisfy, on a run that had no turn after its join)."""
    from hil.bench import Sample
    from hil.metrics import turn_times

    course = [0.0] * 100 + [math.radians(5.0 * k * 0.1) for k in range(1, 181)] + \
        [math.radians(90.0)] * 400
    leader = [Sample(0.1 * k, 0, 0.0, 0.0, 0.0, c, 20.0, "navigation", "navigation",
                     leader_id=0, role="leader") for k, c in enumerate(course)]
    turning = turn_times(leader, 0)
    follower = [Sample(s.t, 1, 60.0, 0.0, 0.0, s.course, 20.0, "maintain", "formation",
                       5.0 if s.t in turning else 1.0, 0.0, 0.0, leader_id=0,
                       role="follower") for s in leader]
    sc = load_scenario("v3").with_(join_s=5.0, duration_s=0.1 * (len(course) - 1), count=2)
    res = BenchResult(sc, "predictive", leader + follower, {0: "1", 1: "2"}, 0, 1.0, {})
    ph = compute_metrics(res)["aircraft"]["2"]["phases"]
    flown = [s for s in follower if s.t >= sc.join_s]
    n_turn = sum(s.t in turning for s in flown)
    assert 0 < n_turn < len(flown)
    assert ph["turn"] == {"rms": pytest.approx(5.0), "max": 5.0, "samples": n_turn}
    assert ph["straight"] == {"rms": pytest.approx(1.0), "max": 1.0,
                              "samples": len(flown) - n_turn}


def test_leader_loss_reforms_around_the_successor() -> None:
    """The leader's radio goes silent at 120 s: the followers hold, then loiter... and the
    succession makes aircraft 1 the leader; without a mission it flies on the formation's
    heading, and aircraft 2 re-forms on it."""
    sc = load_scenario("leader_loss").with_(fdm="pointmass", duration_s=200.0)
    with Bench(sc) as bench:
        res = bench.run()
        assert bench.supervisors[1].leader_id == 1 and bench.supervisors[2].leader_id == 1
        assert bench.supervisors[1].role == "leader"
    late = [s for s in res.samples if s.aircraft == 2 and s.t >= 180.0]
    assert late and all(math.hypot(s.err_along, s.err_cross) < 10.0 for s in late)
    lead = [s for s in res.samples if s.aircraft == 1 and s.t >= 180.0]
    assert {s.module for s in lead} == {"navigation"}
    assert max(s.course for s in lead) - min(s.course for s in lead) < math.radians(5)


def _straight_rms(res: BenchResult, after: float) -> float:
    errs = [s.err_along ** 2 + s.err_cross ** 2 for s in res.samples
            if s.t >= after and not math.isnan(s.err_along)]
    return math.sqrt(sum(errs) / len(errs))


@pytest.mark.slow
def test_crosswind_is_flown_through_the_wind_triangle(monkeypatch: pytest.MonkeyPatch) -> None:
    """In a 6 m/s crosswind (JSBSim), commanding the modules' course and ground speed as
    heading and airspeed leaves a standing slot error; through the wind estimate it does
    not."""
    from supervisor.app import Supervisor

    sc = load_scenario("v3").with_(duration_s=80.0, wind_ned=(0.0, -6.0, 0.0))
    with Bench(sc) as bench:
        compensated = _straight_rms(bench.run(), 50.0)
    monkeypatch.setattr(Supervisor, "_air_command", lambda self, cmd, wind, **kw: cmd)
    with Bench(sc) as bench:
        raw = _straight_rms(bench.run(), 50.0)
    assert compensated < 2.0, compensated
    assert raw > 3.0 * compensated, (raw, compensated)


def test_samples_record_whom_each_supervisor_follows(pointmass_run: BenchResult) -> None:
    assert {(s.aircraft, s.leader_id, s.role) for s in pointmass_run.samples} == {
        (0, 0, "leader"), (1, 0, "follower"), (2, 0, "follower")}


def test_faults_weather_and_timeouts_in_one_short_flight() -> None:
    """Point mass, 40 s: a wind change, a GPS bias on aircraft 1, the leader's radio silent
    10-13 s (then back), and aircraft 2's supervisor killed 20-32 s with its autopilot set
    to loiter on timeout."""
    from hil.scenario import AutopilotSettings, Fault, WindChange

    base = load_scenario("v3")
    sc = base.with_(fdm="pointmass", duration_s=40.0, join_s=5.0,
                    wind_changes=(WindChange(5.0, 0.0, 4.0, 5.0),),
                    autopilot=AutopilotSettings(per_aircraft=((2, "loiter"),)),
                    faults=(Fault("leader_lost", 10.0, 13.0),
                            Fault("kill_supervisor", 20.0, 32.0, 2),
                            Fault("gps_error", 1.0, math.inf, 1, bias_north_m=5.0)))
    with Bench(sc) as bench:
        res = bench.run()
        assert bench.autopilots[2].fallback is None  # the supervisor took it back
        assert bench.autopilots[2].on_timeout == "loiter"
        assert bench.autopilots[1].on_timeout == "own_plan"
        assert bench.radio.is_silenced(0, 11.0) and not bench.radio.is_silenced(0, 14.0)
        assert bench.aircraft[0].pm.wind == (4.0, 0.0)
    dead = [s for s in res.samples if s.aircraft == 2 and 20.0 <= s.t < 32.0]
    assert dead and all(s.leader_id is None and s.role == "" for s in dead)
    # the dead follower's autopilot circled: its course swept far round
    sweep = sum(abs(math.remainder(b.course - a.course, 2 * math.pi))
                for a, b in itertools.pairwise(dead))
    assert sweep > math.radians(120.0)
    # aircraft 1 keeps out of the loiter's way (its formation file says aircraft 2's
    # autopilot loiters), then keeps its slot as it believes it (its GPS is 5 m north):
    # about 5 m off once the loiter is behind (the leader keeps out of the dead follower's
    # way too, as it no longer gives way, so the slot settles a second later than before)
    at = {(s.aircraft, s.t): s for s in res.samples}
    gap = min(math.hypot(s.x - at[1, s.t].x, s.y - at[1, s.t].y) for s in dead
              if (1, s.t) in at)
    assert gap > sc.personal_space
    assert any(s.mode == "collision_avoidance" for s in res.samples
               if s.aircraft == 1 and 20.0 <= s.t < 32.0)
    late = [s for s in res.samples if s.aircraft == 1 and s.t >= 35.0]
    assert all(4.0 < math.hypot(s.err_along, s.err_cross) < 6.0 for s in late)
    m = compute_metrics(res)
    assert m["aircraft"]["3"]["formation_losses"] >= 1


def test_each_flight_model_s_supervisors_lead_its_autopilot_s_heading_lag() -> None:
    """The bench sets the predictive follower's heading_lead_s to its autopilot's lag, as an
    integrator does, and for the JSBSim autopilot (whose lag grows with airspeed) the speed
    that lag holds at (the thesis baseline takes no such setting)."""
    from hil.bench import HEADING_LAG_S, HEADING_LAG_SPEED, supervisor_config

    for fdm, lag, speed in (("jsbsim", 2.7, 20.0), ("pointmass", 1.0, None)):
        sc = load_scenario("v3").with_(fdm=fdm)
        cfg = supervisor_config(sc, "2", 1, "unused", "predictive")
        assert cfg.params["formation"]["heading_lead_s"] == lag == HEADING_LAG_S[fdm]
        assert cfg.params["formation"].get("heading_lead_speed") == speed
        assert HEADING_LAG_SPEED[fdm] == (speed or 0.0)
        assert supervisor_config(sc, "2", 1, "unused", "thesis").params["formation"] == {}
