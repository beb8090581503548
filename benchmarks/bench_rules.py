"""One decision tick of the rule engine: facts update + run + read, for 2, 10 and 50 peers.

Every tick all peer distances change (as in flight), a peer's zone changes now and then, the
proposals change, and the leader's age grows and resets, so the rules re-match each tick.
Two fact-update strategies are measured in the same run: in place (``modify``, only changed
slots; the engine's default) and retract-and-assert of every input fact (``replace``).
Target: p99 <= 2 ms with 10 peers.

    .venv/bin/python benchmarks/bench_rules.py [--ticks N]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

from supervisor.model import Mode, Module, Proposal, Zone
from supervisor.rules import LeaderFacts, OwnFacts, PeerFacts, RuleEngine, TickInput

RULES = Path(__file__).resolve().parents[1] / "rules"
ZONES = (Zone.FAR, Zone.SYNCHRONIZATION, Zone.SYNCHRONIZATION, Zone.FAR, Zone.PERSONAL,
         Zone.FAR, Zone.EMERGENCY)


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


def measure(peers: int, update: str, ticks: int) -> list[float]:
    """Tick durations (s) after a warm-up."""
    inputs = [scenario(peers, k) for k in range(ticks + 50)]
    out: list[float] = []
    with RuleEngine(RULES, update=update) as engine:  # type: ignore[arg-type]
        for k, inp in enumerate(inputs):
            t0 = time.perf_counter()
            d = engine.tick(inp)
            dt = time.perf_counter() - t0
            if d.fallback:
                raise SystemExit(f"unexpected fallback: {d.reason}")
            if k >= 50:
                out.append(dt)
    return out


def pct(values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1) in milliseconds."""
    return statistics.quantiles(values, n=100, method="inclusive")[int(q * 100) - 1] * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    print(f"rule engine decision tick, {args.ticks} ticks each (ms)")
    print(f"{'peers':>5} {'strategy':>8} {'p50':>7} {'p99':>7} {'max':>7}")
    for peers in (2, 10, 50):
        res = {}
        for update in ("modify", "replace"):
            t = measure(peers, update, args.ticks)
            res[update] = t
            print(f"{peers:>5} {update:>8} {pct(t, 0.5):7.3f} {pct(t, 0.99):7.3f} "
                  f"{max(t) * 1e3:7.3f}")
        ratio50 = pct(res["replace"], 0.5) / pct(res["modify"], 0.5)
        ratio99 = pct(res["replace"], 0.99) / pct(res["modify"], 0.99)
        print(f"{peers:>5}  replace/modify: p50 x{ratio50:.2f}, p99 x{ratio99:.2f}")
    p99 = pct(measure(10, "modify", args.ticks), 0.99)
    print(f"target p99 <= 2 ms at 10 peers (modify): {p99:.3f} ms "
          f"{'MET' if p99 <= 2.0 else 'NOT MET'}")


if __name__ == "__main__":
    main()
