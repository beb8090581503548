"""Per-tick cost of the supervisor's modules for 2, 10 and 50 peers.

Prints p50/p99 in microseconds of:

* ``cpa loop`` vs ``cpa_many``: the baseline pairwise loop of :func:`cpa` against the
  vectorised :func:`cpa_many` (which includes packing the states into arrays), with the
  ratio, and the bare :func:`cpa_arrays` kernel on ready arrays, for a range of peer counts;
* ``assess scalar`` vs ``assess vector``: :meth:`CollisionAvoidance.assess` forced down each
  path (each includes dead-reckoning every peer to ``now``), with the ratio; this is where
  ``VECTOR_THRESHOLD`` comes from;
* ``avoid quiet``: :meth:`CollisionAvoidance.update` with every peer far (assessment only);
* ``avoid busy``: the same with an intruder keeping station in personal space, so the
  resolution runs (against every watched peer) on every tick; ``busy wind``: the same with a
  wind estimate (candidate speeds per course, trajectories flown in the air mass);
* ``all modules``: the formation controller (``supervisor.formation.make_controller``, default
  algorithm) plus collision avoidance fed its proposal, as one supervisor tick does.

The scenario is deterministic (seeded): own aircraft at the origin, peers spread in a
+-300 m box around it with random courses, states advanced 0.1 s per tick.

Usage: ``python benchmarks/bench_modules.py [--ticks 600] [--peers 2 10 50] [--seed 1]``
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import time
from collections.abc import Callable

import numpy as np

import supervisor.avoidance.resolution as resolution
from supervisor.avoidance import (
    VECTOR_THRESHOLD,
    AvoidanceParams,
    CollisionAvoidance,
    cpa,
    cpa_arrays,
    cpa_many,
)
from supervisor.avoidance.cpa import state_arrays
from supervisor.model import AircraftLimits, LocalState, Module, Proposal
from supervisor.wind import Wind

LIMITS = AircraftLimits()
PARAMS = AvoidanceParams(personal_space=20.0, emergency_space=10.0)
DT = 0.1


def make_peers(n: int, rng: random.Random, intruder: bool) -> dict[int, LocalState]:
    """``n`` peers in a +-300 m box (all farther than 80 m), optionally one intruder."""
    peers: dict[int, LocalState] = {}
    pid = 2
    if intruder:
        # Flies with own aircraft 15 m ahead: stays in personal space on every tick.
        peers[pid] = LocalState(2.0, 15.0, 100.0, 20.0, 0.0, 0.0, 0.0)
        pid += 1
    while len(peers) < n:
        x, y = rng.uniform(-300, 300), rng.uniform(-300, 300)
        if math.hypot(x, y) < 80.0:
            continue
        peers[pid] = LocalState(
            x,
            y,
            rng.uniform(80, 120),
            rng.uniform(16, 26),
            rng.uniform(0, 2 * math.pi),
            0.0,
            -rng.uniform(0, 0.5),
        )
        pid += 1
    return peers


def advance(states: dict[int, LocalState], k: int) -> dict[int, LocalState]:
    """The peers as reported at tick ``k`` (each dead-reckoned, keeping its data age)."""
    dt = k * DT
    return {i: s.predict(s.t + dt) for i, s in states.items()}


def measure(fn: Callable[[int], object], ticks: int) -> tuple[float, float]:
    """p50 and p99 (us) of ``fn(k)`` for ``k`` in ``range(ticks)``, after a short warm-up."""
    for k in range(min(20, ticks)):
        fn(k)
    samples = []
    clock = time.perf_counter_ns
    for k in range(ticks):
        t0 = clock()
        fn(k)
        samples.append((clock() - t0) / 1000.0)
    samples.sort()
    return statistics.median(samples), samples[min(len(samples) - 1, int(0.99 * len(samples)))]


def own_at(k: int) -> LocalState:
    return LocalState(0.0, 20.0 * k * DT, 100.0, 20.0, 0.0, 0.0, k * DT)


def bench_cpa(n: int, ticks: int, rng: random.Random) -> tuple[tuple[float, float], ...]:
    """Loop of :func:`cpa` vs :func:`cpa_many` vs the bare :func:`cpa_arrays` kernel."""
    frames = [list(advance(make_peers(n, rng, False), k).values()) for k in range(4)]
    arrays = [state_arrays(f) for f in frames]
    own = own_at(0)
    own_pos = np.array([own.x, own.y, own.z])
    own_vel = np.array([own.ve, own.vn, own.vertical_speed])

    def loop(k: int) -> object:
        return [cpa(own, s) for s in frames[k % 4]]

    def many(k: int) -> object:
        return cpa_many(own, frames[k % 4])

    def kernel(k: int) -> object:
        pos, vel = arrays[k % 4]
        return cpa_arrays(pos - own_pos, vel - own_vel)

    return measure(loop, ticks), measure(many, ticks), measure(kernel, ticks)


def bench_assess(n: int, ticks: int, rng: random.Random) -> tuple[tuple[float, float], ...]:
    base = make_peers(n, rng, False)
    frames = [advance(base, k) for k in range(ticks + 20)]
    results = []
    saved = resolution.VECTOR_THRESHOLD
    for threshold in (10**9, -1):  # force scalar, then vector
        resolution.VECTOR_THRESHOLD = threshold
        ca = CollisionAvoidance(1, LIMITS, PARAMS)

        def tick(k: int, ca: CollisionAvoidance = ca) -> object:
            return ca.assess(own_at(k), frames[k], k * DT)

        results.append(measure(tick, ticks))
    resolution.VECTOR_THRESHOLD = saved
    return tuple(results)


def bench_update(
    n: int, ticks: int, rng: random.Random, intruder: bool, wind: Wind | None = None
) -> tuple[float, float]:
    base = make_peers(n, rng, intruder)
    frames = [advance(base, k) for k in range(ticks + 20)]
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    wish = Proposal(Module.FORMATION, heading=0.0, altitude=100.0, speed=20.0, urgency=0.5)

    def tick(k: int) -> object:
        return ca.update(own_at(k), frames[k], k * DT, wish, wind=wind)

    return measure(tick, ticks)


def bench_all(n: int, ticks: int, rng: random.Random) -> tuple[float, float] | None:
    try:
        from supervisor.formation import SlotGeometry, make_controller
    except ImportError:
        return None
    base = make_peers(n, rng, True)
    frames = [advance(base, k) for k in range(ticks + 20)]
    ctrl = make_controller(limits=LIMITS)
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    slot = SlotGeometry(along=-30.0, cross=30.0, up=0.0, distance_min=30.0, distance_max=60.0)
    leader_id = max(base)

    def tick(k: int) -> object:
        own = own_at(k)
        peers = frames[k]
        form = ctrl.update(own, peers[leader_id], slot, k * DT)
        return ca.update(own, peers, k * DT, form.proposal, extra_margin=form.margin)

    return measure(tick, ticks)


def fmt(p: tuple[float, float]) -> str:
    return f"{p[0]:9.1f} {p[1]:9.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--ticks", type=int, default=600, help="timed ticks per case (default 600)")
    ap.add_argument(
        "--peers",
        type=int,
        nargs="+",
        default=[2, 10, 50],
        help="peer counts for the module table (default 2 10 50)",
    )
    ap.add_argument(
        "--cpa-peers",
        type=int,
        nargs="+",
        default=[2, 4, 8, 12, 16, 50],
        help="peer counts for the CPA/assess baseline (default 2 4 8 12 16 50)",
    )
    ap.add_argument("--seed", type=int, default=1, help="scenario seed (default 1)")
    args = ap.parse_args(argv)
    if args.ticks < 10 or min(args.peers + args.cpa_peers) < 1:
        ap.error("need --ticks >= 10 and peer counts >= 1")
    rng = random.Random(args.seed)
    t_start = time.perf_counter()

    print(
        f"baseline: pairwise loop vs numpy (p50/p99 us, {args.ticks} ticks; "
        f"VECTOR_THRESHOLD = {VECTOR_THRESHOLD})"
    )
    print(
        f"{'peers':>5} | {'cpa loop':>19} | {'cpa_many':>19} | {'ratio':>5} | "
        f"{'cpa_arrays kernel':>19} | {'assess scalar':>19} | {'assess vector':>19} | "
        f"{'ratio':>5}"
    )
    for n in args.cpa_peers:
        loop, many, kernel = bench_cpa(n, args.ticks, rng)
        scal, vect = bench_assess(n, args.ticks, rng)
        print(
            f"{n:5d} | {fmt(loop)} | {fmt(many)} | {loop[0] / many[0]:5.2f} | "
            f"{fmt(kernel)} | {fmt(scal)} | {fmt(vect)} | {scal[0] / vect[0]:5.2f}"
        )
    print("(ratio = loop / numpy at p50: > 1 means numpy is faster)")
    print()
    print(f"modules per tick (p50/p99 us, {args.ticks} ticks)")
    print(
        f"{'peers':>5} | {'avoid quiet':>19} | {'avoid busy':>19} | {'busy wind':>19} | "
        f"{'all modules':>19} | {'busy/quiet':>10}"
    )
    for n in args.peers:
        quiet = bench_update(n, args.ticks, rng, intruder=False)
        busy = bench_update(n, args.ticks, rng, intruder=True)
        everything = bench_all(n, args.ticks, rng)
        # own scenario stream, so adding this case leaves the others' scenarios as they were
        windy = bench_update(
            n, args.ticks, random.Random(args.seed + n), intruder=True, wind=Wind(3.0, -6.0)
        )
        all_text = fmt(everything) if everything else f"{'n/a (no formation)':>19}"
        print(
            f"{n:5d} | {fmt(quiet)} | {fmt(busy)} | {fmt(windy)} | {all_text} | "
            f"{busy[0] / quiet[0]:10.2f}"
        )
    print(f"\ntotal {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
