"""The real-time bench's host-side parts (no SocketCAN needed): the run directory it writes
for the supervisor processes, the CLI's errors, process supervision with fake children, and
the wall-clock pacing. The flight itself runs over vcan: tests/vcan/test_realtime_bench.py."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from hil.bench import build_formation, supervisor_config
from hil.cli.main import main as hil_bench
from hil.realtime import (
    Pacer,
    RealtimeBench,
    SupervisorProcess,
    channels_for,
    missing_interfaces,
    require_interfaces,
    stop_all,
    write_run_dir,
)
from hil.scenario import Scenario, load_scenario
from supervisor.cli.cmd_check import check_all
from supervisor.config import load_config
from supervisor.errors import BusError, SupervisorError
from supervisor.formation.spec import load_formation

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def scenario() -> Scenario:
    return load_scenario("v3_realtime")


def _write(sc: Scenario, run_dir: Path) -> dict[int, Path]:
    formation = build_formation(sc)
    ids = [d.aircraft_id for d in formation.drones]
    channels = dict(zip(ids, channels_for(len(ids)), strict=True))
    return write_run_dir(sc, formation, run_dir, channels, sc.algorithm)


# -- the run directory ----------------------------------------------------------------------

def test_run_dir_has_one_socketcan_config_per_aircraft(scenario: Scenario,
                                                        tmp_path: Path) -> None:
    configs = _write(scenario, tmp_path)
    assert sorted(configs) == [0, 1, 2]
    assert (tmp_path / "formation.json").is_file()
    for k, (i, path) in enumerate(sorted(configs.items())):
        cfg = load_config(path)
        assert cfg.aircraft_id == i
        assert cfg.can.interface == "socketcan"
        assert cfg.can.channel == f"vcan{k}"
        assert cfg.formation_file == tmp_path / "formation.json"
        assert cfg.formation_drone == cfg.name


def test_run_dir_configs_have_the_in_process_bench_settings(scenario: Scenario,
                                                           tmp_path: Path) -> None:
    sc = scenario.with_(algorithm="thesis", radio_hz=4.0)
    configs = _write(sc, tmp_path)
    formation = build_formation(sc)
    for d in formation.drones:
        got = load_config(configs[d.aircraft_id])
        want = supervisor_config(sc, d.name, d.aircraft_id, "unused", "thesis")
        for f in ("name", "aircraft_id", "algorithm", "loop_hz", "heartbeat_hz",
                  "own_state_hz", "limits", "timeouts", "home", "low_battery_percent"):
            assert getattr(got, f) == getattr(want, f), f
        assert got.own_state_hz == 4.0


def test_run_dir_formation_file_is_the_scenarios_formation(scenario: Scenario,
                                                          tmp_path: Path) -> None:
    _write(scenario, tmp_path)
    assert load_formation(tmp_path / "formation.json").to_dict() == \
        build_formation(scenario).to_dict()


def test_run_dir_configs_pass_the_services_own_check(scenario: Scenario,
                                                    tmp_path: Path) -> None:
    """What ``supervisor run`` checks before it starts: config, DBC, formation, rules."""
    for path in _write(scenario, tmp_path).values():
        assert check_all(str(path)) == []


def test_run_dir_with_awkward_path_still_parses(scenario: Scenario, tmp_path: Path) -> None:
    run_dir = tmp_path / 'run "quoted" \\ dir é'
    configs = _write(scenario, run_dir)
    assert load_config(configs[0]).formation_file == run_dir / "formation.json"


# -- interfaces and the CLI -----------------------------------------------------------------

def test_channels_follow_prefix_and_offset() -> None:
    assert channels_for(3) == ["vcan0", "vcan1", "vcan2"]
    assert channels_for(2, "can", 4) == ["can4", "can5"]


def test_missing_interfaces_are_named_with_the_fix(tmp_path: Path) -> None:
    (tmp_path / "vcan0").mkdir()
    assert missing_interfaces(["vcan0", "vcan1", "vcan2"], tmp_path) == ["vcan1", "vcan2"]
    with pytest.raises(BusError) as exc:
        require_interfaces(["vcan0", "vcan1", "vcan2"], tmp_path)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "vcan1, vcan2 missing" in msg
    assert "ip link add dev vcan1 type vcan" in msg
    assert "run-in-uml.sh" in msg
    require_interfaces(["vcan0"], tmp_path)  # present: no error


def test_bench_without_interfaces_fails_before_starting_anything(scenario: Scenario,
                                                                 tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    with pytest.raises(BusError, match="nosuchbus0, nosuchbus1, nosuchbus2 missing"):
        RealtimeBench(scenario, run_dir, channel_prefix="nosuchbus")
    assert not run_dir.exists()


def test_cli_realtime_without_interfaces_is_one_line(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    rc = hil_bench(["fly", "v3_realtime", "--mode", "realtime", "--channel-prefix",
                    "nosuchbus", "--no-plots", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert err.startswith("hil-bench: error: SocketCAN interfaces nosuchbus0")
    assert "run-in-uml.sh" in err


def test_cli_rejects_an_unknown_mode(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        hil_bench(["fly", "v3_realtime", "--mode", "lockstep"])
    assert exc.value.code == 2
    assert "invalid choice: 'lockstep'" in capsys.readouterr().err


def test_cli_help_describes_realtime(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        hil_bench(["fly", "--help"])
    out = capsys.readouterr().out
    assert "--mode {inprocess,realtime}" in out
    assert "--channel-prefix" in out


# -- process supervision with fake children -------------------------------------------------

def _fake(code: str) -> Callable[[Path], list[str]]:
    """A fake supervisor: a tiny Python script (the config path is its argument)."""
    return lambda config: [sys.executable, "-c", code, str(config)]


def _wait_for_line(p: SupervisorProcess, text: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if p.log is not None and text in p.log.read_text():
            return
        time.sleep(0.02)
    raise AssertionError(f"{text!r} not in {p.log}")


def test_child_that_exits_by_itself_is_one_crash(tmp_path: Path) -> None:
    p = SupervisorProcess("2", tmp_path / "c.toml", tmp_path, command=_fake(
        "import sys; print('starting', sys.argv[1]); print('error: bus gone'); sys.exit(3)"))
    p.start()
    assert p.proc is not None
    p.proc.wait(timeout=10)
    ev = p.check(4.2)
    assert ev is not None and (ev.kind, ev.t, ev.returncode) == ("crash", 4.2, 3)
    assert ev.last_line == "error: bus gone"
    assert p.check(4.3) is None  # reported once
    assert "c.toml" in (tmp_path / "supervisor-2.log").read_text()


def test_child_running_is_no_crash(tmp_path: Path) -> None:
    p = SupervisorProcess("1", tmp_path / "c.toml", tmp_path,
                          command=_fake("import time; time.sleep(30)"))
    p.start()
    try:
        assert p.running
        assert p.check(1.0) is None
        with pytest.raises(RuntimeError, match="already running"):
            p.start()
    finally:
        stop_all([p], timeout=5.0)
    assert not p.running
    assert p.check(2.0) is None  # stopped when asked: not a crash


def test_sigterm_stops_a_child_and_its_loop_stats_are_read(tmp_path: Path) -> None:
    code = ("import signal, sys, time\n"
            "def stop(*a):\n"
            "    print('INFO supervisor: stopped after 57 ticks (2 overruns, max tick 12.5 ms)')\n"
            "    sys.exit(0)\n"
            "signal.signal(signal.SIGTERM, stop)\n"
            "print('ready', flush=True)\n"
            "time.sleep(30)\n")
    p = SupervisorProcess("3", tmp_path / "c.toml", tmp_path, command=_fake(code))
    p.start()
    _wait_for_line(p, "ready")
    stop_all([p], timeout=10.0)
    assert p.proc is not None and p.proc.returncode == 0
    assert p.loop_stats() == {"ticks": 57, "overruns": 2, "max_tick_ms": 12.5}


def test_child_ignoring_sigterm_is_killed_after_the_timeout(tmp_path: Path) -> None:
    code = ("import signal, time\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "print('ready', flush=True)\n"
            "time.sleep(60)\n")
    p = SupervisorProcess("2", tmp_path / "c.toml", tmp_path, command=_fake(code))
    p.start()
    _wait_for_line(p, "ready")
    t0 = time.monotonic()
    stop_all([p], timeout=0.5)
    assert time.monotonic() - t0 < 10.0
    assert p.proc is not None and p.proc.returncode == -9
    assert p.loop_stats() is None


def test_killed_child_restarts_with_its_own_log(tmp_path: Path) -> None:
    code = "import sys, time; print('run', flush=True); time.sleep(30)"
    p = SupervisorProcess("2", tmp_path / "c.toml", tmp_path, command=_fake(code))
    p.start()
    try:
        first = p.pid
        p.kill(10.0)
        assert not p.running
        assert p.check(10.1) is None  # a fault we injected, not a crash
        p.restart(13.0)
        assert p.running and p.pid != first
        assert [e.kind for e in p.events] == ["killed", "restarted"]
        assert p.events[0].returncode == -9
        assert [x.name for x in p.logs] == ["supervisor-2.log", "supervisor-2-restart1.log"]
        _wait_for_line(p, "run")
    finally:
        stop_all([p], timeout=5.0)


def test_stop_all_shares_one_timeout(tmp_path: Path) -> None:
    code = ("import signal, time\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "print('ready', flush=True)\n"
            "time.sleep(60)\n")
    procs = [SupervisorProcess(str(k), tmp_path / "c.toml", tmp_path, command=_fake(code))
             for k in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        _wait_for_line(p, "ready")
    t0 = time.monotonic()
    stop_all(procs, timeout=1.0)
    assert time.monotonic() - t0 < 8.0  # not three timeouts in a row plus start-up
    assert all(not p.running for p in procs)
    stop_all(procs, timeout=1.0)  # again: nothing left to do, no error


# -- pacing ---------------------------------------------------------------------------------

class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.slept.append(round(s, 6))
        self.t += s


def test_pacer_on_time_sleeps_to_each_step() -> None:
    c = FakeClock()
    p = Pacer(0.1, clock=c, sleep=c.sleep)
    p.start()
    k = 0
    for _ in range(5):
        p.wait_for(k)
        c.t += 0.03  # the step's work
        k = p.next_step(k)
    assert k == 5
    assert p.overruns == 0 and p.skipped == 0
    assert c.slept == [0.07, 0.07, 0.07, 0.07]  # step 0 is due at once


def test_pacer_late_step_runs_the_next_at_once() -> None:
    c = FakeClock()
    p = Pacer(0.1, clock=c, sleep=c.sleep)
    p.start()
    p.wait_for(0)
    c.t += 0.15  # overran into step 1's slot
    assert p.next_step(0) == 1
    p.wait_for(1)
    assert c.slept == []
    assert p.overruns == 1 and p.skipped == 0
    assert math.isclose(p.max_late_s, 0.05)


def test_pacer_skips_steps_it_fell_behind() -> None:
    c = FakeClock()
    p = Pacer(0.1, clock=c, sleep=c.sleep)
    p.start()
    p.wait_for(0)
    c.t += 0.35  # stalled for three and a half steps
    assert p.next_step(0) == 3
    assert p.overruns == 1 and p.skipped == 2
    p.wait_for(3)
    c.t += 0.01
    assert p.next_step(3) == 4  # back on schedule
    assert p.overruns == 1


def test_realtime_error_joins_the_exception_tree() -> None:
    from hil.realtime import RealtimeSetupError

    assert issubclass(RealtimeSetupError, SupervisorError)
    assert issubclass(RealtimeSetupError, RuntimeError)


def test_realtime_stats_are_json_ready() -> None:
    from hil.realtime import RealtimeStats

    st = RealtimeStats(channels={"1": "vcan0"}, exit_codes={"1": 0},
                       supervisor_loop={"1": None})
    assert json.loads(json.dumps(st.to_dict()))["channels"] == {"1": "vcan0"}


def test_supervisors_die_with_a_killed_bench() -> None:
    """A bench killed with SIGKILL leaves no child running (PR_SET_PDEATHSIG)."""
    import os
    import signal as sig
    import subprocess
    import sys
    import time

    code = ("import subprocess, time; from hil.realtime import _die_with_parent; "
            "p = subprocess.Popen(['sleep', '60'], preexec_fn=_die_with_parent); "
            "print(p.pid, flush=True); time.sleep(60)")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        child = int(parent.stdout.readline())
        parent.send_signal(sig.SIGKILL)
        parent.wait(10)

        def alive() -> bool:
            try:
                stat = Path(f"/proc/{child}/stat").read_text()
                state = stat.rsplit(")", 1)[1].split()[0]
            except FileNotFoundError:
                return False
            return state not in ("Z", "X")

        deadline = time.monotonic() + 5.0
        while alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        if alive():
            os.kill(child, sig.SIGKILL)
            raise AssertionError("the child outlived its killed parent")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
