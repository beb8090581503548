"""One decision tick of the rule engine: facts update + run + read, for 2, 10 and 50 peers.

Every tick all peer distances change (as in flight), a peer's zone changes now and then, the
proposals change, and the leader's age grows and resets, so the rules re-match each tick.

The process is set up as the supervisor's is: the supervisor package and the CAN contract
are loaded (tens of thousands of live objects), and between two ticks ``--churn`` objects
are left behind in reference cycles (caught exceptions with their tracebacks, log records,
closures: garbage only the cyclic collector frees), so that Python's garbage collector runs
every few ticks, and now and then a full collection over the whole heap.

Per tick both the wall time and the thread's CPU time are measured. A wall-time tail that
the CPU time does not have is time the thread spent off the CPU (other processes on a
loaded machine), not work the engine did; the load average at start and end is printed so a
loaded-machine tail shows as such. Garbage collections that ran inside a measured tick are
counted.

Compared in the same run (ratios against the engine's defaults):

* fact update in place (``modify``, only changed slots; the default) against
  retract-and-assert of every input fact (``replace``);
* the collector paused during the tick (``gc_pause=True``, the default) against not paused;
* the cost of one full collection before and after ``freeze_startup_objects()``.

Target: p99 <= 2 ms with 10 peers.

    .venv/bin/python benchmarks/bench_rules.py [--ticks N] [--warmup N] [--churn N]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import supervisor.app  # noqa: F401  (the supervisor's heap, as in flight)
from supervisor.io.contract import Contract
from supervisor.model import Mode, Module, Proposal, Zone
from supervisor.rules import (
    LeaderFacts,
    OwnFacts,
    PeerFacts,
    RuleEngine,
    TickInput,
    freeze_startup_objects,
)

RULES = Path(__file__).resolve().parents[1] / "rules"
ZONES = (Zone.FAR, Zone.SYNCHRONIZATION, Zone.SYNCHRONIZATION, Zone.FAR, Zone.PERSONAL,
         Zone.FAR, Zone.EMERGENCY)
TARGET_P99_MS = 2.0


def scenario(peers: int, k: int) -> TickInput:
    """Tick ``k`` of a formation flight with ``peers`` other aircraft."""
    now = k * 0.05
    return TickInput(
        now=now,
        own=OwnFacts(2, x=20.0 * now, y=1.0, z=100.0, speed=20.0, course=0.5,
                     altitude=100.0, battery_percent=90.0 - now * 0.01),
        leader=LeaderFacts(1, 0.05 * (k % 7), heading=0.5 + 0.01 * math.sin(now),
                           altitude=100.0, speed=20.0),
        peers=[PeerFacts(i + 1, 60.0 + 10.0 * i + math.sin(now + i),
                         ZONES[(k // 20 + i) % len(ZONES)] if i < 3 else Zone.FAR,
                         tcpa=5.0 + i, dcpa=30.0, age=0.05 * ((k + i) % 5))
               for i in range(peers)],
        proposals=[
            Proposal(Module.FORMATION, heading=0.5 + 0.001 * k, speed=20.0,
                     mode=Mode.MAINTAIN if k % 50 < 40 else Mode.SYNCHRONIZATION),
            Proposal(Module.COLLISION_AVOIDANCE, heading=1.0, urgency=0.5),
            Proposal(Module.NAVIGATION, heading=0.4),
        ],
        succession=(1, 2, 3),
    )


@dataclass
class Result:
    """Per-tick wall and CPU times (s), and the collections that ran inside ticks."""

    wall: list[float]
    cpu: list[float]
    gc_runs: int
    gc_s: float


class _GcWatch:
    """Counts collections and their duration through ``gc.callbacks``."""

    def __init__(self) -> None:
        self.runs = 0
        self.seconds = 0.0
        self._t0 = 0.0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        else:
            self.runs += 1
            self.seconds += time.perf_counter() - self._t0


def _litter(n: int) -> None:
    """Leave ``n`` objects behind that only the cyclic garbage collector can free."""
    for _ in range(n):
        cycle: dict[str, object] = {}
        cycle["self"] = cycle


def measure(peers: int, ticks: int, warmup: int, churn: int, *, update: str = "modify",
            gc_pause: bool = True) -> Result:
    """Tick durations after ``warmup`` ticks, with ``churn`` cyclic garbage objects per tick."""
    inputs = [scenario(peers, k) for k in range(ticks + warmup)]
    watch = _GcWatch()
    wall: list[float] = []
    cpu: list[float] = []
    runs = 0
    spent = 0.0
    gc.callbacks.append(watch)
    try:
        with RuleEngine(RULES, update=update, gc_pause=gc_pause) as engine:  # type: ignore[arg-type]
            for k, inp in enumerate(inputs):
                _litter(churn)
                r0, s0 = watch.runs, watch.seconds
                c0 = time.thread_time()
                t0 = time.perf_counter()
                d = engine.tick(inp)
                t1 = time.perf_counter()
                c1 = time.thread_time()
                if d.fallback:
                    raise SystemExit(f"unexpected fallback: {d.reason}")
                if k >= warmup:
                    wall.append(t1 - t0)
                    cpu.append(c1 - c0)
                    runs += watch.runs - r0
                    spent += watch.seconds - s0
    finally:
        gc.callbacks.remove(watch)
    return Result(wall, cpu, runs, spent)


def pct(values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1) in milliseconds."""
    return statistics.quantiles(values, n=1000, method="inclusive")[round(q * 1000) - 1] * 1e3


def full_collection_ms(repeat: int = 5) -> float:
    """The median duration (ms) of one full collection in this process, now."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        gc.collect()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e3


def load() -> str:
    """Load average, and Linux's CPU pressure (share of time some task waited for a CPU)."""
    one, five, fifteen = os.getloadavg()
    text = f"{one:.2f} {five:.2f} {fifteen:.2f}"
    try:
        with open("/proc/pressure/cpu") as f:
            some = f.readline().split()  # some avg10=.. avg60=.. avg300=.. total=..
        text += f", CPU pressure {some[1].split('=')[1]}% (10 s) {some[2].split('=')[1]}% (60 s)"
    except (OSError, IndexError):
        pass
    return text


def row(label: str, r: Result) -> str:
    return (f"{label:<24} {pct(r.wall, 0.5):7.3f} {pct(r.wall, 0.99):7.3f} "
            f"{max(r.wall) * 1e3:7.3f} | {pct(r.cpu, 0.5):7.3f} {pct(r.cpu, 0.99):7.3f} "
            f"{max(r.cpu) * 1e3:7.3f} | {r.gc_runs:5d} {r.gc_s * 1e3:8.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--ticks", type=int, default=5000, help="measured ticks per case")
    parser.add_argument("--warmup", type=int, default=500, help="unmeasured ticks first")
    parser.add_argument("--churn", type=int, default=100,
                        help="cyclic garbage objects the rest of the supervisor leaves per tick")
    args = parser.parse_args()
    Contract.load()  # the DBC, as the supervisor holds it
    cpus = os.cpu_count()
    print(f"rule engine decision tick: {args.ticks} ticks per case after {args.warmup} "
          f"warm-up, churn {args.churn} objects/tick; {cpus} CPUs, load average at start "
          f"{load()}")
    print(f"{'case':<24} {'wall ms':^23} | {'thread CPU ms':^23} | gc in ticks")
    print(f"{'':<24} {'p50':>7} {'p99':>7} {'max':>7} | {'p50':>7} {'p99':>7} {'max':>7} | "
          f"{'runs':>5} {'total ms':>8}")
    results: dict[tuple[int, str], Result] = {}
    for peers in (2, 10, 50):
        for update in ("modify", "replace"):
            r = measure(peers, args.ticks, args.warmup, args.churn, update=update)
            results[(peers, update)] = r
            print(row(f"{peers} peers {update}", r))
        m, rp = results[(peers, "modify")], results[(peers, "replace")]
        print(f"{'':<24} replace/modify: p50 x{pct(rp.wall, 0.5) / pct(m.wall, 0.5):.2f}, "
              f"p99 x{pct(rp.wall, 0.99) / pct(m.wall, 0.99):.2f}")
    unpaused = measure(10, args.ticks, args.warmup, args.churn, gc_pause=False)
    paused = results[(10, "modify")]
    print(row("10 peers gc not paused", unpaused))
    ratio99 = pct(unpaused.wall, 0.99) / pct(paused.wall, 0.99)
    print(f"{'':<24} not paused/paused: p99 x{ratio99:.2f}, "
          f"max x{max(unpaused.wall) / max(paused.wall):.2f}")
    before = full_collection_ms()
    frozen = freeze_startup_objects()
    after = full_collection_ms()
    frozen_unpaused = measure(10, args.ticks, args.warmup, args.churn, gc_pause=False)
    gc.unfreeze()
    print(row("10 peers frozen, unpaused", frozen_unpaused))
    print(f"one full collection: {before:.2f} ms; after freeze_startup_objects() "
          f"({frozen} objects): {after:.3f} ms (x{before / max(after, 1e-6):.0f})")
    wall99, cpu99 = pct(paused.wall, 0.99), pct(paused.cpu, 0.99)
    off = [w - c for w, c in zip(paused.wall, paused.cpu, strict=True)]
    print(f"10 peers: time off the CPU inside a tick (wall - CPU): p50 {pct(off, 0.5):.3f} ms, "
          f"p99 {pct(off, 0.99):.3f} ms, max {max(off) * 1e3:.3f} ms")
    verdict = "MET" if wall99 <= TARGET_P99_MS else "NOT MET"
    print(f"target p99 <= {TARGET_P99_MS:g} ms at 10 peers (modify, gc paused): wall "
          f"{wall99:.3f} ms {verdict}; thread CPU {cpu99:.3f} ms "
          f"{'MET' if cpu99 <= TARGET_P99_MS else 'NOT MET'}; load average at end {load()}")
    if verdict != "MET" and cpu99 <= TARGET_P99_MS:
        print("  the wall-time tail is time off the CPU (machine load), not engine work")


if __name__ == "__main__":
    main()
