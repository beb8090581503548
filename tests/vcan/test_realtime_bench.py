"""The real-time bench over real SocketCAN: three ``supervisor run`` processes on vcan0..vcan2,
the JSBSim aircraft, autopilots and radio in this process, paced by the wall clock.

Runs inside the User-Mode Linux guest (tests/vcan_plugin.py) at a real-time factor of 1: one
slow CPU shared by four Python processes, so the bounds on timing are loose and the ones on
behaviour are what the lock-step bench also meets on this scenario (slot error RMS about
4 m, maximum about 9 m; minimum separation 36 m).
"""

from __future__ import annotations

import math
import os
import signal
import sys
from pathlib import Path
from typing import Any

import pytest
from vcan_tools import parse_candump_line, require_interface

from hil.cli.cmd_fly import realtime_summary
from hil.metrics import summary_table, write_outputs
from hil.realtime import RealtimeBench, RealtimeResult, RealtimeSetupError, realtime_metrics
from hil.scenario import Fault, load_scenario

pytestmark = pytest.mark.vcan

SUP_STATUS, SUP_COMMAND, AP_STATUS = 0x090, 0x080, 0x103


#: The flight model here, flown without leader intent. Under User-Mode Linux one slow CPU
#: runs the bench and three supervisor processes; after the intent and mission merges the
#: bench no longer kept up (a clean-clone CI: 212 of 601 steps overran, 475 telemetry frames
#: of 500, a restarted supervisor still starting at the end; with the point mass alone 257
#: overran). With the point mass and intent off it keeps up (which of the two matters more
#: was not isolated). What these tests check is the processes, the buses and the pacing;
#: intent is tested in-process (tests/test_intent_bench.py).
UML_FDM = "pointmass"


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], RealtimeResult,
                                                               Path]:
    for ch in ("vcan0", "vcan1", "vcan2"):
        require_interface(ch)
    out = tmp_path_factory.mktemp("v3_realtime")
    sc = load_scenario("v3_realtime").with_(fdm=UML_FDM, leader_intent="off")
    with RealtimeBench(sc, out) as bench:
        res = bench.run()
    metrics = realtime_metrics(res)
    write_outputs(res, metrics, out)
    print(summary_table(metrics))  # shown when a test fails, and with -s
    print(realtime_summary(metrics["realtime"]))
    return metrics, res, out


def test_every_supervisor_process_ran_and_stopped_cleanly(
        flight: tuple[dict[str, Any], RealtimeResult, Path]) -> None:
    m, _, out = flight
    rt = m["realtime"]
    assert rt["channels"] == {"1": "vcan0", "2": "vcan1", "3": "vcan2"}
    assert rt["crashes"] == 0 and rt["kills"] == 0
    assert rt["exit_codes"] == {"1": 0, "2": 0, "3": 0}
    for name in ("1", "2", "3"):
        # 2 Hz heartbeats for 60 s, heard all along
        assert rt["status_frames"][name] >= 100, name
        assert rt["supervisor_alive_percent"][name] >= 95.0, name
        loop = rt["supervisor_loop"][name]  # its own "stopped after N ticks" line
        assert loop is not None and loop["ticks"] >= 550, name
        log = (out / f"supervisor-{name}.log").read_text()
        assert f"on socketcan:{rt['channels'][name]}" in log


def test_followers_were_in_control_and_kept_their_slots(
        flight: tuple[dict[str, Any], RealtimeResult, Path]) -> None:
    m, _, _ = flight
    rt = m["realtime"]
    assert m["aircraft"]["1"]["role"] == "leader"
    assert rt["in_control_percent"]["1"] == 0.0  # the leader flies its own plan
    for name in ("2", "3"):
        a = m["aircraft"][name]
        assert a["role"] == "follower"
        assert rt["in_control_percent"][name] >= 90.0, name
        assert a["mode_percent"]["maintain"] >= 50.0, name
        assert a["slot_error_rms"]["total"] < 10.0, name  # after join_s
        assert a["slot_error_max"]["total"] < 25.0, name
        assert a["formation_losses"] == 0, name
    assert m["min_separation_m"] > m["emergency_space_m"]
    assert m["min_separation_m"] > 20.0  # not even the personal space was entered


def test_the_run_kept_real_time(flight: tuple[dict[str, Any], RealtimeResult, Path]) -> None:
    m, _, _ = flight
    rt = m["realtime"]
    steps = round(m["duration_s"] / 0.1) + 1
    assert rt["steps"] + rt["skipped_steps"] == steps
    assert rt["overruns"] <= 0.25 * steps
    assert rt["skipped_steps"] <= 0.05 * steps
    # Kept real time, measured against the schedule: no step began more than 1 s (ten
    # steps) after it was due. The real-time factor (duration / wall time) is close to 1
    # by construction (the pacer skips steps rather than drift, tested in
    # test_realtime_cli), so bounding it proved nothing and was at the mercy of a loaded
    # host; a stalled bench shows in the lateness and the skipped steps instead.
    assert rt["max_late_s"] < 1.0


def test_the_buses_carried_the_contract_between_processes(
        flight: tuple[dict[str, Any], RealtimeResult, Path]) -> None:
    m, res, out = flight
    assert len(res.can_logs) == 3
    for k, name in enumerate(("1", "2", "3")):
        ids: dict[int, int] = {}
        for line in (out / f"can-{name}.log").read_text().splitlines():
            f = parse_candump_line(line.removesuffix(" R").removesuffix(" T"))
            if f is not None:
                assert f.channel == f"vcan{k}"
                ids[f.arbitration_id] = ids.get(f.arbitration_id, 0) + 1
        # the supervisor process's commands (10 Hz) and heartbeats; the autopilot's telemetry
        assert ids.get(SUP_COMMAND, 0) >= 500 and ids.get(SUP_STATUS, 0) >= 100
        assert ids.get(AP_STATUS, 0) >= 500
    for name, c in m["realtime"]["bench_io"].items():
        assert c.get("rx_bad_total", 0) == 0, (name, c)
    assert m["radio"]["delivered"] > 0


#: The restart test's flight: follower 3 is killed at 2 s and started again at 4 s. A
#: ``supervisor run`` starting beside a running bench under User-Mode Linux took 15 s once
#: and more than 32 s another time (its imports, run at a small share of the one slow CPU,
#: are most of it; 1 s on this machine's host), so the flight leaves it 41 s to come back.
RESTART_FLIGHT_S = 45.0


def test_killed_supervisor_restarts_and_a_crash_is_counted(tmp_path: Path) -> None:
    """Fault ``kill_supervisor`` SIGKILLs follower 3's process and starts it again; a SIGKILL
    from outside (follower 2) is a crash: counted and reported, the bench flies on."""
    for ch in ("vcan0", "vcan1", "vcan2"):
        require_interface(ch)
    sc = load_scenario("v3_realtime").with_(
        fdm=UML_FDM, leader_intent="off",
        duration_s=RESTART_FLIGHT_S, join_s=0.0,
        faults=(Fault("kill_supervisor", at_s=2.0, until_s=4.0, aircraft=2),))
    with RealtimeBench(sc, tmp_path) as bench:
        crashed: list[int] = []

        def progress(frac: float) -> None:
            if frac >= 0.6 and not crashed:
                pid = bench.procs[1].pid
                assert pid is not None
                os.kill(pid, signal.SIGKILL)
                crashed.append(pid)

        res = bench.run(progress)
    rt = res.realtime
    assert crashed
    assert (rt.kills, rt.restarts, rt.crashes) == (1, 1, 1)
    assert [e["kind"] for e in rt.events["3"]] == ["killed", "restarted"]
    assert [(e["kind"], e["returncode"]) for e in rt.events["2"]] == [("crash", -9)]
    assert rt.events["1"] == []
    restart_log = tmp_path / "supervisor-3-restart1.log"
    assert restart_log.is_file()
    assert rt.exit_codes["3"] == 0 and rt.exit_codes["2"] == -9
    killed = [s for s in res.samples if s.aircraft == 2 and 3.6 <= s.t <= 4.0]
    assert killed and all(s.mode == "unattended" for s in killed)
    back = [s.t for s in res.samples if s.aircraft == 2 and s.t > 4.0 and s.mode != "unattended"]
    tail = restart_log.read_text(errors="replace").strip().splitlines()[-1:]
    assert back, f"the restarted supervisor sent no heartbeat in {RESTART_FLIGHT_S - 4.0:g} s " \
                 f"(its log ends: {tail})"
    print(f"restarted supervisor back after {back[0] - 4.0:.1f} s")
    last = {s.aircraft: s for s in res.samples if s.t == res.samples[-1].t}
    # the restarted one flies on: in its slot, or keeping clear of the crashed one, whose
    # autopilot flies on without a supervisor
    assert last[2].mode in ("maintain", "synchronization", "collision_avoidance")
    assert last[1].mode == "unattended"  # the crashed one is gone
    assert all(math.isfinite(s.x) for s in res.samples)


def test_supervisor_dying_at_start_up_is_a_clear_error(tmp_path: Path) -> None:
    for ch in ("vcan0", "vcan1", "vcan2"):
        require_interface(ch)
    code = "import sys; print('supervisor: error: cannot open the bus'); sys.exit(2)"
    with pytest.raises(RealtimeSetupError) as exc:
        RealtimeBench(load_scenario("v3_realtime"), tmp_path,
                      command=lambda cfg: [sys.executable, "-c", code])
    msg = str(exc.value)
    assert "exited with status 2 before its first heartbeat" in msg
    assert "cannot open the bus" in msg
