"""Fly every shipped scenario (``hil/scenarios/*.toml``) as shipped and check the one rule
that holds for all of them: no two aircraft inside emergency space after the join.

The developers' guide says no change may let two aircraft pass inside emergency space on
any scenario we ship; the test suite flies a few of them, this flies them all (JSBSim,
in-process, lock-step: the same figures on every machine), one process per core. It prints
one line per scenario (closest approach after the join against its emergency space, formation
losses, the worse follower's straight and turn RMS, the wall time), the closest one, and
exits 1 if any is inside emergency space (2 if one could not be flown). A change to
avoidance or formation keeping should be run through it before it lands: a regression in
``v3_delay3`` (5.3 m) went unnoticed for a stop because only campaigns were flown.

About 10 minutes on 2 idle cores (``survey_v3`` alone is 20 minutes of flight):
``PYTHONPATH=. python benchmarks/bench_scenarios.py [--only v3,v5] [--skip-longer-than 600]
[--workers N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from hil.scenario import SCENARIO_DIR, load_scenario


def fly_one(path: str, out: str) -> dict[str, Any]:
    """Fly one scenario file; its figures (or its error)."""
    from hil.cli.cmd_fly import fly_scenario
    from hil.sweep import Variant, row

    t0 = time.perf_counter()
    try:
        sc = load_scenario(path)
        run_dir = Path(out) / sc.name
        m = fly_scenario(sc, run_dir, plots=False, quiet=True)
    except Exception as exc:  # a scenario that cannot be flown is a finding too
        return {"name": Path(path).stem, "error": f"{type(exc).__name__}: {exc}".splitlines()[0]}
    # the worst follower's figures, as campaigns and sweeps judge a flight (hil.sweep.row:
    # an aircraft killed for good counts in the losses, not in the slot error)
    r = row(Variant(sc, sc.seed, None, sc.algorithm, run_dir), m)
    return {"name": sc.name, "duration_s": sc.duration_s,
            "min_sep": r["min_sep_after_join"],
            "at_s": m.get("min_separation_after_join_at_s"),
            "pair": m.get("min_separation_after_join_pair"),
            "emergency": sc.emergency_space, "losses": r["losses"],
            "straight": r["straight_rms"], "turn": r["turn_rms"],
            "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated scenario names")
    ap.add_argument("--skip-longer-than", type=float, default=math.inf, metavar="S",
                    help="skip scenarios whose flight is longer than S seconds")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default="", help="keep each flight's outputs here")
    args = ap.parse_args(argv)
    names = {n for n in args.only.split(",") if n}
    paths = sorted(p for p in SCENARIO_DIR.glob("*.toml") if not names or p.stem in names)
    todo = [p for p in paths if load_scenario(p).duration_s <= args.skip_longer_than]
    skipped = [p.stem for p in paths if p not in todo]
    out = args.out or tempfile.mkdtemp(prefix="bench-scenarios-")
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        futures = [pool.submit(fly_one, str(p), out) for p in todo]
        for fut in as_completed(futures):
            r = fut.result()
            rows.append(r)
            if "error" in r:
                print(f"{r['name']:28s} ERROR {r['error']}", flush=True)
                continue
            flag = "  INSIDE EMERGENCY SPACE" if r["min_sep"] < r["emergency"] else ""
            print(f"{r['name']:28s} {r['duration_s']:6.0f} s  closest {r['min_sep']:6.1f} m "
                  f"(emergency {r['emergency']:4.1f} m, {r['pair']} at {r['at_s']} s)  "
                  f"losses {r['losses']:2d}  straight {r['straight']:6.2f} m  turn "
                  f"{r['turn']:6.2f} m  {r['wall_s']:5.0f} s wall{flag}", flush=True)
    flown = [r for r in rows if "error" not in r]
    inside = [r for r in flown if r["min_sep"] < r["emergency"]]
    errors = [r for r in rows if "error" in r]
    print(f"\n{len(flown)} scenarios flown in {time.perf_counter() - t0:.0f} s wall "
          f"({args.workers} workers), {len(errors)} could not be flown, skipped: "
          f"{', '.join(skipped) or 'none'}; outputs in {out}")
    if flown:
        c = min(flown, key=lambda r: r["min_sep"] - r["emergency"])
        print(f"closest to its emergency space: {c['name']} {c['min_sep']:.1f} m "
              f"(emergency {c['emergency']:.1f} m)")
    print(f"inside emergency space: {len(inside)}"
          + (": " + ", ".join(r["name"] for r in inside) if inside else ""))
    return 2 if errors else (1 if inside else 0)


if __name__ == "__main__":
    sys.exit(main())
