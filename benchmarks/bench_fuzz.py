"""Fuzz the receive path with 10^6 frames (issue 11's target): prints one line per seed.

Own telemetry and three peers fly a known truth; mutated frames (random ids, lengths and
payloads, bit-flips of the valid frames) are mixed in (``tests/fuzz_frames.py``). The line
says how many valid frames were delivered, how many were lost to a CRC collision, and how
many implausible peer states the state manager trusted (the target: none). Exit status 1 if
any implausible state was trusted or any valid frame was lost for another reason.

Run: ``nice .venv/bin/python benchmarks/bench_fuzz.py [--frames 1000000] [--seeds 1]``
(about 0.4 ms a frame: the state manager is updated after every frame).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fuzz_frames import run


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000, help="mutated frames per seed")
    ap.add_argument("--per-step", type=int, default=40, help="mutated frames per 100 ms step")
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    logging.disable(logging.CRITICAL)
    bad = False
    for seed in range(1, args.seeds + 1):
        t0 = time.perf_counter()
        r = run(steps=max(1, args.frames // args.per_step), mutated_per_step=args.per_step,
                seed=seed, channel=f"bench-fuzz-{seed}")
        print(f"seed {seed}: {r.line} ({time.perf_counter() - t0:.0f} s)", flush=True)
        for text in r.implausible_trusted[:5]:
            print(f"  implausible: {text}")
        bad |= bool(r.implausible_trusted) or r.valid_lost_other > 0
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
