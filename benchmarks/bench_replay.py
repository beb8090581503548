"""``supervisor replay`` of a 240 s three-aircraft bench log for one aircraft: target <= 5 s.

Flies the scenario (default v3, 240 s, point-mass aircraft; ``--fdm jsbsim`` for JSBSim)
into a scratch directory, then replays one follower's log with the config the bench wrote,
as ``supervisor replay`` does (config, log read and checked, ticks planned, the supervisor
run lock-step, the diff). Baselines measured in the same run, on the same log:

* reading the log alone with python-can's ``LogReader`` and decoding every frame with the
  contract (the floor of any replay: no supervisor at all);
* the bench's own flight, per aircraft (the same supervisor ticks, plus the aircraft
  models, autopilots and radio).

Wall time and this process's CPU time are both printed, with the load average: on a
shared machine the wall time of a loaded run exceeds its CPU time. The replay must
reproduce the recorded decisions (0 diff intervals) or the figure does not count.

    .venv/bin/python benchmarks/bench_replay.py [--scenario v3] [--duration 240]
        [--fdm pointmass|jsbsim] [--aircraft 2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import tempfile
import time
from pathlib import Path

from hil.bench import Bench
from hil.scenario import load_scenario
from supervisor.io.contract import Contract
from supervisor.io.replay import read_log
from supervisor.replay.session import run_session
from supervisor.rules.engine import freeze_startup_objects

TARGET_S = 5.0


def _read_only(log: Path) -> float:
    """Seconds to read and decode every frame of ``log`` (no supervisor)."""
    t0 = time.perf_counter()
    contract = Contract.load()
    for msg in read_log(log):
        with contextlib.suppress(ValueError):
            contract.decode(msg.arbitration_id, msg.data)
    return time.perf_counter() - t0


def main() -> None:
    """Fly, replay, print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--scenario", default="v3")
    ap.add_argument("--duration", type=float, default=240.0)
    ap.add_argument("--fdm", choices=("pointmass", "jsbsim"), default="pointmass")
    ap.add_argument("--aircraft", default="2", help="the aircraft (name) to replay")
    ap.add_argument("--repeat", type=int, default=3, help="replays (the best one counts)")
    args = ap.parse_args()
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        sc = load_scenario(args.scenario).with_(fdm=args.fdm, duration_s=args.duration)
        t0 = time.perf_counter()
        with Bench(sc, log_dir=out) as bench:
            bench.run()
            count = len(bench.supervisors)
        fly_s = time.perf_counter() - t0
        log = out / f"can-{args.aircraft}.log"
        cfg = out / f"supervisor-{args.aircraft}.toml"
        read_s = min(_read_only(log) for _ in range(args.repeat))
        freeze_startup_objects()
        best = None
        for _ in range(args.repeat):
            c0 = time.process_time()
            s = run_session(log, cfg)
            cpu = time.process_time() - c0
            if best is None or s.wall_s < best[0]:
                best = (s.wall_s, cpu, s)
        assert best is not None
        wall, cpu, s = best
    load1 = os.getloadavg()
    ticks = len(s.plan.ticks)
    ok = wall <= TARGET_S and not s.intervals
    ok_cpu = cpu <= TARGET_S and not s.intervals
    print(f"replay of {args.scenario} ({args.fdm}, {args.duration:g} s, {count} aircraft), "
          f"aircraft {args.aircraft}: {ticks} ticks, {len(s.plan.inputs)} input frames")
    print(f"  replay      {wall:6.2f} s wall, {cpu:6.2f} s CPU  ({1e3 * wall / ticks:.2f} ms "
          f"per tick; {args.duration / wall:.0f}x faster than the flight's real time)")
    print(f"  baseline    {read_s:6.2f} s  log read and decoded only (python-can + contract); "
          f"replay = {wall / read_s:.1f}x")
    print(f"  baseline    {fly_s / count:6.2f} s  the bench's flight per aircraft ({fly_s:.1f} s "
          f"for {count}); replay = {wall / (fly_s / count):.2f}x")
    print(f"  diff        {len(s.intervals)} interval(s) against the recorded decisions")
    print(f"  load average {load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} cores")
    print(f"target <= {TARGET_S:g} s with 0 diff intervals: wall {'PASS' if ok else 'FAIL'}, "
          f"CPU {'PASS' if ok_cpu else 'FAIL'}"
          + ("" if ok or not ok_cpu else " (wall time lost to other processes: see the load)"))


if __name__ == "__main__":
    main()
