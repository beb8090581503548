"""How fast the bench's flight dynamics run, against JSBSim's own c172p in the same run.

Prints JSBSim steps per second and the real-time factor of: one ``uav28`` through
:class:`hil.fdm.JSBSimAircraft`, three of them in one process (the bench's formation, stepped
in lock-step 0.1 s slices as the bench does), and JSBSim's stock ``c172p`` stepped with a
bare ``fdm.run()`` loop at the same rate as the baseline. Ratios are uav28 vs c172p.

Usage: ``python benchmarks/bench_fdm.py [--seconds 120] [--dt 0.01] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import jsbsim

from hil.fdm import JSBSimAircraft


def bench_c172p(seconds: float, dt: float) -> float:
    """Wall time (s) of ``seconds`` of c172p cruise flight with a bare ``run()`` loop."""
    jsbsim.FGJSBBase().debug_lvl = 0
    fdm = jsbsim.FGFDMExec(str(Path(jsbsim.__file__).parent))
    fdm.set_debug_level(0)
    if not fdm.load_model("c172p"):
        raise RuntimeError("c172p did not load")
    fdm.set_dt(dt)
    fdm["ic/h-sl-ft"] = 3000.0
    fdm["ic/vc-kts"] = 100.0
    fdm["propulsion/set-running"] = -1
    fdm.run_ic()
    fdm["fcs/throttle-cmd-norm"] = 0.7
    fdm["fcs/mixture-cmd-norm"] = 1.0
    steps = round(seconds / dt)
    run = fdm.run
    t0 = time.perf_counter()
    for _ in range(steps):
        run()
    return time.perf_counter() - t0


def bench_uav28(n: int, seconds: float, dt: float) -> float:
    """Wall time (s) of ``seconds`` of flight of ``n`` uav28 aircraft in lock-step slices.

    The aircraft turn and climb during the run so the autopilot is busy, as in the bench.
    """
    aircraft = [JSBSimAircraft(lat_deg=47.0, lon_deg=8.0 + 0.001 * i, alt_m=300.0,
                               heading_rad=0.0, speed_mps=20.0, dt=dt) for i in range(n)]
    try:
        slice_s = 0.1
        t0 = time.perf_counter()
        for k in range(round(seconds / slice_s)):
            if k % 200 == 0:
                for i, ac in enumerate(aircraft):
                    ac.set_targets(math.radians(90.0 * ((k // 200) % 4)), 300.0 + 10.0 * i,
                                   20.0 + i)
            for ac in aircraft:
                ac.run_for(slice_s)
                ac.state()
        return time.perf_counter() - t0
    finally:
        for ac in aircraft:
            ac.shutdown()


def main() -> int:
    """Run the benchmark and print figures and ratios."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=120.0, help="simulated seconds per case")
    p.add_argument("--dt", type=float, default=0.01, help="JSBSim step (s)")
    p.add_argument("--repeat", type=int, default=3, help="best of N repeats")
    a = p.parse_args()
    steps = round(a.seconds / a.dt)
    c172 = min(bench_c172p(a.seconds, a.dt) for _ in range(a.repeat))
    one = min(bench_uav28(1, a.seconds, a.dt) for _ in range(a.repeat))
    three = min(bench_uav28(3, a.seconds, a.dt) for _ in range(a.repeat))
    print(f"dt = {a.dt} s ({1 / a.dt:.0f} Hz), {a.seconds:.0f} s simulated per case, best of "
          f"{a.repeat}")
    print(f"{'case':<28}{'steps/s':>12}{'real-time x':>14}{'vs c172p':>10}")
    rows = (("c172p bare run() (baseline)", c172, 1), ("uav28 x1 (JSBSimAircraft)", one, 1),
            ("uav28 x3 (JSBSimAircraft)", three, 3))
    for name, wall, n in rows:
        print(f"{name:<28}{n * steps / wall:>12,.0f}{a.seconds / wall:>14,.0f}"
              f"{(n * steps / wall) / (steps / c172):>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
