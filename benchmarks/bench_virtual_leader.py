"""A V around a virtual leader against the same V behind a real leader (issue 16's bar: every
slot-error figure of the virtual V within 20 % of the real one, or better).

Flies ``v3`` and ``v3_virtual`` (JSBSim, 240 s each, lock-step: about 30-40 s each here)
and prints, per follower, the slot error's total RMS, its RMS in turns and in straight
flight, and its maximum, with the ratio virtual / real. Exits 1 if a ratio is above 1.2
(a difference under 1 cm counts as none: the straight-flight figures are centimetres).

Run: ``.venv/bin/python benchmarks/bench_virtual_leader.py``
"""

from __future__ import annotations

import sys

from hil.bench import Bench
from hil.metrics import compute_metrics
from hil.scenario import load_scenario

FIGURES = ("total RMS", "turn RMS", "straight RMS", "max")
BAR = 1.2


def figures(name: str) -> dict[str, tuple[float, ...]]:
    """Per wing follower of scenario ``name``: the slot-error figures (m)."""
    with Bench(load_scenario(name)) as bench:
        m = compute_metrics(bench.run())
    return {n: (a["slot_error_rms"]["total"], a["phases"]["turn"]["rms"],
                a["phases"]["straight"]["rms"], a["slot_error_max"]["total"])
            for n, a in m["aircraft"].items() if n in ("2", "3")}


def main() -> int:
    real, virtual = figures("v3"), figures("v3_virtual")
    ok = True
    print(f"{'follower':<9}{'figure':<14}{'real V':>8}{'virtual V':>11}{'ratio':>7}")
    for n in ("2", "3"):
        for what, r, v in zip(FIGURES, real[n], virtual[n], strict=True):
            ratio = v / r if r > 0 else float("inf")
            bad = v > BAR * r + 0.01
            ok &= not bad
            print(f"{n:<9}{what:<14}{r:>8.3f}{v:>11.3f}{ratio:>7.2f}" + ("  > 1.2" if bad else ""))
    print("within 20 %" if ok else "NOT within 20 %")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
