"""Instructions per aircraft-second of the in-process bench, counted by callgrind.

On a shared machine wall and CPU time swing with the other work; instruction counts do not.
This flies the same V formation as ``bench_rtf.py`` (``--mode full``: the whole bench;
``--mode fdm``: JSBSim alone, stepped to the same schedule) under valgrind's callgrind and
counts only the flight loop: a one-second warm-up, the imports and the bench set-up are
left out (callgrind's collection is switched on and off around the loop by client requests,
through a tiny C helper built with ``cc`` on first use). Needs valgrind (with its headers,
``valgrind/callgrind.h``) and a C compiler. Slow: about 30x a normal run.

Run: ``.venv/bin/python benchmarks/bench_instructions.py [--aircraft 3] [--duration 30]
[--mode full|fdm]``. Prints ``Ir/ac-s``: instructions per simulated aircraft-second.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

_HELPER = r"""
#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION;
                      CALLGRIND_TOGGLE_COLLECT; }
void cg_stop(void) { CALLGRIND_TOGGLE_COLLECT; CALLGRIND_DUMP_STATS_AT("loop");
                     CALLGRIND_STOP_INSTRUMENTATION; }
"""
WARMUP_S = 1.0


def helper(workdir: Path) -> Path:
    src, lib = workdir / "cgctl.c", workdir / "libcgctl.so"
    src.write_text(_HELPER)
    subprocess.run(["cc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
    return lib


def fly(mode: str, n: int, duration: float, lib: str) -> float:
    """The loop, inside valgrind: returns the simulated aircraft-seconds it counted."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_rtf import benches

    from hil.bench import CONTROL_DT, Sample

    cg = ctypes.CDLL(lib)
    group = benches(n, duration)
    try:
        if mode == "full":
            samples: list[Sample] = []
            warm = round(WARMUP_S / CONTROL_DT)
            for k in range(warm):
                for b in group:
                    b.step(k, samples)
            cg.cg_start()
            for k in range(warm, group[0].steps + 1):
                for b in group:
                    b.step(k, samples)
            cg.cg_stop()
            return (duration - WARMUP_S) * n
        aircraft = [ac for b in group for ac in b.aircraft.values()]
        cg.cg_start()
        for _ in range(round(duration / CONTROL_DT)):
            for ac in aircraft:
                ac.run_for(CONTROL_DT)
                ac.state()
        cg.cg_stop()
        return duration * n
    finally:
        for b in group:
            b.shutdown()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", type=int, default=3)
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds")
    ap.add_argument("--mode", choices=["full", "fdm"], default="full")
    ap.add_argument("--inner", metavar="LIB", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.inner:
        print(f"acs={fly(args.mode, args.aircraft, args.duration, args.inner)}")
        return
    if shutil.which("valgrind") is None:
        sys.exit("bench_instructions: needs valgrind")
    with tempfile.TemporaryDirectory() as tmp:
        lib = helper(Path(tmp))
        out = Path(tmp) / "cg.out"
        run = subprocess.run(
            ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--collect-atstart=no",
             f"--callgrind-out-file={out}.%p", sys.executable, __file__, "--inner", str(lib),
             "--mode", args.mode, "--aircraft", str(args.aircraft),
             "--duration", str(args.duration)],
            capture_output=True, text=True, env=os.environ)
        acs = re.search(r"^acs=([\d.]+)$", run.stdout, re.M)
        dumps = [p for p in Path(tmp).glob("cg.out.*")
                 if "Trigger: Client Request: loop" in p.read_text(errors="replace")]
        if run.returncode or acs is None or not dumps:
            sys.exit(f"bench_instructions: the flight failed\n{run.stdout}\n{run.stderr}")
        total = re.search(r"^(?:summary|totals): (\d+)", dumps[0].read_text(), re.M)
        assert total is not None
        ir = int(total.group(1))
        print(f"{args.mode} {args.aircraft} aircraft, {float(acs.group(1)):.0f} aircraft-s: "
              f"{ir:,} instructions, {ir / float(acs.group(1)) / 1e6:.2f} M Ir/ac-s")


if __name__ == "__main__":
    main()
