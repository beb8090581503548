"""In-process bench real-time factor for 3, 10 and 50 aircraft (target: >= 50x for 3).

Each size flies V formations of JSBSim aircraft in lock step: the full bench (aircraft,
autopilot nodes, radio link, one supervisor per aircraft ticking at 10 Hz, every frame
through the IO managers and the CAN contract), without CAN logs or plots. The contract's
4-bit aircraft ids allow 16 aircraft per radio network, so 50 aircraft fly as four
formations of 12-13, each on its own radio network, stepped together in one process.

Baseline in the same run: the same aircraft with the flight dynamics alone (JSBSim stepped
to the same schedule, no CAN, no supervisors), which bounds what the bench can reach; the
ratio says what the supervisors and the CAN traffic cost on top.

``ms/aircraft-s`` is wall time, ``CPU ms/ac-s`` the process's CPU time (what to compare on
a shared machine). Each figure is the median of ``--repeat`` runs, after one short warm-up
flight (the first run in a process pays for first-use costs the bench's steady state does
not have).

Run: ``.venv/bin/python benchmarks/bench_rtf.py [--sizes 3 10 50] [--duration 60] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from hil.bench import CONTROL_DT, Bench, Sample
from hil.scenario import load_scenario


def split(n: int, per_network: int = 16) -> list[int]:
    """``n`` aircraft as evenly sized formations of at most ``per_network``."""
    groups = -(-n // per_network)
    base, extra = divmod(n, groups)
    return [base + (1 if k < extra else 0) for k in range(groups)]


def benches(n: int, duration: float) -> list[Bench]:
    sc = load_scenario("v10")
    out = []
    try:
        for k, count in enumerate(split(n)):
            out.append(Bench(sc.with_(name=f"rtf{n}-{k}", count=count, duration_s=duration,
                                      seed=sc.seed + k, fdm="jsbsim")))
    except BaseException:
        for b in out:
            b.shutdown()
        raise
    return out


def full_rtf(n: int, duration: float) -> tuple[float, float]:
    """The full bench's real-time factor for ``n`` aircraft, and its CPU time per
    aircraft-second (ms, this process's: unlike the wall time, not stretched by other work
    on the machine)."""
    group = benches(n, duration)
    try:
        samples: list[Sample] = []
        steps = group[0].steps
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(steps + 1):
            for b in group:
                b.step(k, samples)
        cpu_ms = 1000.0 * (time.process_time() - c0) / (duration * n)
        return duration / (time.perf_counter() - t0), cpu_ms
    finally:
        for b in group:
            b.shutdown()


def fdm_rtf(n: int, duration: float) -> float:
    group = benches(n, duration)
    try:
        aircraft = [ac for b in group for ac in b.aircraft.values()]
        steps = round(duration / CONTROL_DT)
        t0 = time.perf_counter()
        for _ in range(steps):
            for ac in aircraft:
                ac.run_for(CONTROL_DT)
                ac.state()
        return duration / (time.perf_counter() - t0)
    finally:
        for b in group:
            b.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[3, 10, 50])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per size (median reported)")
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()[0]:.2f} (2 cores; other work skews this)")
    full_rtf(3, 5.0)  # warm-up
    print(f"{'aircraft':>8} {'networks':>9} {'bench RTF':>10} {'FDM-only RTF':>13} "
          f"{'ratio':>6} {'ms/aircraft-s':>14} {'CPU ms/ac-s':>12}  runs")
    for n in args.sizes:
        runs = [full_rtf(n, args.duration) for _ in range(max(1, args.repeat))]
        full = statistics.median(r for r, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        fdm = statistics.median(fdm_rtf(n, args.duration) for _ in range(max(1, args.repeat)))
        print(f"{n:>8} {len(split(n)):>9} {full:>9.1f}x {fdm:>12.1f}x {full / fdm:>6.2f} "
              f"{1000.0 / (full * n):>14.2f} {cpu:>12.2f}  "
              f"{' '.join(f'{r:.1f}' for r, _ in runs)}")
    print("target: bench RTF >= 50x for 3 aircraft")


if __name__ == "__main__":
    main()
