"""``supervisor replay``: a bench log replayed through the supervisor, lock-step on the log's
clock, reproduces the recorded decisions; changed rules show in the diff where they change
the decision; bad input is one line, exit 2, nothing written.

One short pointmass flight (v3, 30 s) is flown once per module; its logs and configs are
the fixture (nothing large is committed)."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from hil.bench import Bench, supervisor_config
from hil.scenario import load_scenario
from supervisor.app import SHIPPED_RULES
from supervisor.cli.main import main
from supervisor.config import load_config
from supervisor.errors import LogError
from supervisor.io.replay import ReplayBus, read_log
from supervisor.replay.session import run_session

DURATION_S = 30.0
FOLLOWER = "2"


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A 30 s three-aircraft pointmass flight's logs, configs and formation."""
    out = tmp_path_factory.mktemp("flight")
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=DURATION_S)
    with Bench(sc, log_dir=out) as bench:
        bench.run()
    yield out


def _log(flight: Path, name: str = FOLLOWER) -> Path:
    return flight / f"can-{name}.log"


def _cfg(flight: Path, name: str = FOLLOWER) -> Path:
    return flight / f"supervisor-{name}.toml"


def _changed_rules(tmp_path: Path, old: str, new: str, file: str = "arbitration.clp") -> Path:
    rules = tmp_path / "rules"
    shutil.copytree(SHIPPED_RULES, rules)
    path = rules / file
    text = path.read_text(encoding="utf-8")
    assert old in text
    path.write_text(text.replace(old, new), encoding="utf-8")
    return rules


# -- the bench writes what a replay needs -----------------------------------------------------

def test_bench_writes_each_supervisors_config_and_formation_next_to_its_log(
        flight: Path) -> None:
    sc = load_scenario("v3").with_(fdm="pointmass")  # as flown: the config follows the model
    assert (flight / "formation.json").is_file()
    for i, name in enumerate(("1", "2", "3")):
        got = load_config(_cfg(flight, name))
        want = supervisor_config(sc, name, i, "unused", sc.algorithm)
        for f in ("name", "aircraft_id", "algorithm", "loop_hz", "heartbeat_hz",
                  "own_state_hz", "limits", "timeouts", "home", "low_battery_percent",
                  "rules_dir", "params"):
            assert getattr(got, f) == getattr(want, f), f
        assert got.formation_file == flight / "formation.json"


# -- reproducing the flight -------------------------------------------------------------------

@pytest.mark.parametrize("name", ["1", "2", "3"])
def test_replay_of_a_bench_log_reproduces_every_recorded_decision(flight: Path,
                                                                   name: str) -> None:
    s = run_session(_log(flight, name), _cfg(flight, name))
    assert s.plan.has_record
    assert len(s.plan.ticks) == round(DURATION_S / 0.1) + 1
    assert sum(tp.recorded.status is not None for tp in s.plan.ticks) >= 2 * DURATION_S
    assert s.intervals == []
    assert s.flown is None  # the config's rules: one lane


def test_replay_with_a_changed_priority_differs_exactly_where_that_rule_decided(
        flight: Path, tmp_path: Path) -> None:
    # follower-formation below nothing-to-do: wherever formation flew, the autopilot would
    rules = _changed_rules(tmp_path, "(priority 300) (source follower-formation)",
                           "(priority -10) (source follower-formation)")
    s = run_session(_log(flight), _cfg(flight), [rules])
    assert s.flown is not None
    flown = {r.t for r in s.flown.ticks if r.rule == "follower-formation"}
    assert len(flown) > 100
    differing = {s.plan.ticks[k].t for k in range(len(s.plan.ticks))
                 for d in s.intervals if d.start <= s.plan.ticks[k].t <= d.end}
    assert differing == flown
    for d in s.intervals:
        assert d.recorded_rule == "follower-formation"
        assert d.replayed_rule == "nothing-to-do"
        assert "SUP_Command.InControl" in d.fields
        assert d.recorded_mode in ("synchronization", "maintain")
    # the flown rules beside the changed ones still reproduce the record
    assert not any(r.rule == "follower-formation" for r in s.candidate.ticks)


def test_the_same_log_as_asc_and_blf_replays_the_same(flight: Path, tmp_path: Path) -> None:
    frames = read_log(_log(flight))
    for suffix, writer_cls in ((".asc", can.ASCWriter), (".blf", can.BLFWriter)):
        path = tmp_path / f"can-2{suffix}"
        with writer_cls(path) as writer:
            for m in frames:
                writer.on_message_received(m)
        s = run_session(path, _cfg(flight))
        assert s.plan.has_record, suffix
        assert len(s.plan.ticks) == round(DURATION_S / 0.1) + 1, suffix
        assert s.intervals == [], suffix


# -- the command ------------------------------------------------------------------------------

def test_cli_replay_writes_timeline_diff_and_coverage(flight: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    out = tmp_path / "out"
    rc = main(["replay", str(_log(flight)), "--config", str(_cfg(flight)), "--out", str(out),
               "--coverage", "--check"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "0 diff intervals" in text
    timeline = (out / "timeline.csv").read_text().splitlines()
    assert timeline[0].startswith("t_s,mode,module,rule,priority,reason")
    assert len(timeline) == round(DURATION_S / 0.1) + 2
    assert any(",follower-formation,300," in row for row in timeline)
    assert (out / "diff.csv").read_text().splitlines() == [
        "start_s,end_s,ticks,recorded_rule,replayed_rule,recorded_mode,replayed_mode,"
        "recorded_module,replayed_module,fields,recorded_targets,replayed_targets"]
    coverage = dict(row.split(",") for row in (out / "coverage.csv").read_text().splitlines())
    assert int(coverage["follower-formation"]) > 0
    assert coverage["agent-off"] == "0"
    assert "never reached:" in text and "agent-off" in text


def test_cli_replay_check_fails_on_a_changed_rule(flight: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    rules = _changed_rules(tmp_path, "(priority 300) (source follower-formation)",
                           "(priority -10) (source follower-formation)")
    out = tmp_path / "out"
    rc = main(["replay", str(_log(flight)), "--config", str(_cfg(flight)), "--rules",
               str(rules), "--out", str(out), "--check"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "recorded follower-formation" in text and "replayed nothing-to-do" in text
    rows = (out / "diff.csv").read_text().splitlines()
    assert len(rows) >= 2 and ",follower-formation,nothing-to-do," in rows[1]


# -- bad input --------------------------------------------------------------------------------

def _bad(args: list[str], out: Path, capsys: pytest.CaptureFixture[str]) -> str:
    rc = main(["replay", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    return err


def test_truncated_log_is_one_line_naming_file_and_line(flight: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    text = _log(flight).read_text()
    log = tmp_path / "cut.log"
    log.write_text(text[: len(text) // 2 - 7])  # mid-line, as a writer killed while writing
    lines = log.read_text().count("\n") + 1
    err = _bad([str(log), "--config", str(_cfg(flight))], tmp_path / "out", capsys)
    assert f"{log}:{lines}:" in err


def test_corrupt_line_is_one_line_naming_file_and_line(flight: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    lines = _log(flight).read_text().splitlines(keepends=True)
    lines[41] = "(4.100000) vcan1 10#zz\n"
    log = tmp_path / "corrupt.log"
    log.write_text("".join(lines))
    err = _bad([str(log), "--config", str(_cfg(flight))], tmp_path / "out", capsys)
    assert f"{log}:42:" in err


def test_log_without_the_aircrafts_telemetry_is_refused(flight: Path, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    log = tmp_path / "radio-only.log"
    log.write_text("".join(ln for ln in _log(flight).read_text().splitlines(keepends=True)
                           if " 10" not in ln[:20] or "#" not in ln))
    kept = [ln for ln in log.read_text().splitlines() if ln.split()[2][:3] in
            ("100", "101", "102", "103")]
    assert not kept
    err = _bad([str(log), "--config", str(_cfg(flight))], tmp_path / "out", capsys)
    assert str(log) in err and "no autopilot telemetry" in err


def test_another_aircrafts_log_is_refused(flight: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    err = _bad([str(_log(flight, "3")), "--config", str(_cfg(flight, "2"))], tmp_path / "out",
               capsys)
    assert "aircraft 2's log" in err and str(_log(flight, "3")) in err


def test_rules_that_do_not_check_are_one_line_naming_file_and_line(
        flight: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rules = _changed_rules(tmp_path, "(defrule leader-navigation", "(defrule leader-navigation (")
    err = _bad([str(_log(flight)), "--config", str(_cfg(flight)), "--rules", str(rules)],
               tmp_path / "out", capsys)
    assert f"{rules / 'arbitration.clp'}:" in err


def test_missing_log_is_one_line(flight: Path, tmp_path: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    err = _bad([str(tmp_path / "none.log"), "--config", str(_cfg(flight))], tmp_path / "out",
               capsys)
    assert "none.log: log file not found" in err


def test_read_log_refuses_time_going_backwards(tmp_path: Path) -> None:
    log = tmp_path / "back.log"
    log.write_text("(1.000000) vcan0 100#0000000000000000\n"
                   "(0.500000) vcan0 100#0000000000000000\n")
    with pytest.raises(LogError, match=rf"{log}:2: time goes backwards"):
        read_log(log)


# -- the bus backend --------------------------------------------------------------------------

def test_replay_bus_hands_out_released_frames_on_the_logs_clock() -> None:
    frames = [can.Message(timestamp=t, arbitration_id=0x100 + k, data=b"\0" * 8)
              for k, t in enumerate((1.0, 1.5, 2.0))]
    bus = ReplayBus(frames)
    try:
        assert bus.recv(0.0) is None  # nothing released yet
        bus.release(2)
        got = bus.recv(0.0)
        assert got is frames[0] and bus.clock() == 1.0
        assert bus.recv(0.0) is frames[1] and bus.clock() == 1.5
        assert bus.recv(0.0) is None
        bus.set_time(1.7)
        bus.send(can.Message(arbitration_id=0x80, data=b"\1" * 8))
        assert [(m.arbitration_id, m.timestamp) for m in bus.sent] == [(0x80, 1.7)]
        bus.release(3)
        assert bus.recv(0.0) is frames[2]
    finally:
        bus.shutdown()


# -- explain an instant of a replay -----------------------------------------------------------

def test_explain_an_instant_of_a_replay(flight: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["rules", "explain", "--replay", str(_log(flight)), "--config", str(_cfg(flight)),
               "--at", "20.04", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert data["now"] == pytest.approx(20.0)
    assert data["winner"] == "follower-formation"
    assert {c["source"] for c in data["claims"]} >= {"follower-formation", "nothing-to-do"}
    own = next(f["slots"] for f in data["inputs"] if f["template"] == "own")
    assert own["id"] == 1 and own["role"] == "follower"
    timeline = run_session(_log(flight), _cfg(flight)).candidate.ticks
    at = next(r for r in timeline if abs(r.t - 20.0) < 1e-9)
    assert data["decision"]["reason"] == at.reason
