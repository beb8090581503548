"""Flight metrics of a bench run, and its outputs (metrics.json, trajectories CSV).

Slot errors are measured against the TRUE leader (not what the follower believed), in the
leader's frame. A follower "loses the formation" when its slot error exceeds
``loss_threshold`` after the join phase; each such excursion counts once.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from hil.bench import BenchResult, Sample

MODES = ("unattended", "synchronization", "maintain", "collision_avoidance", "navigation",
         "failsafe")


def loss_threshold(spacing: float) -> float:
    """Slot error (m) beyond which a follower is out of the formation."""
    return max(50.0, 1.5 * spacing)


TURN_RATE_THRESHOLD = math.radians(1.0)
TURN_SETTLE_S = 15.0


def turn_times(samples: list[Sample], leader_id: int) -> set[float]:
    """Sample times in the leader's turns: while its true course changes faster than 1 deg/s,
    and for ``TURN_SETTLE_S`` after (the followers' recovery belongs to the turn)."""
    lead = sorted((s for s in samples if s.aircraft == leader_id), key=lambda s: s.t)
    turning_until = -math.inf
    out: set[float] = set()
    for a, b in itertools.pairwise(lead):
        dt = b.t - a.t
        if dt > 0 and abs(math.remainder(b.course - a.course, 2 * math.pi)) / dt \
                > TURN_RATE_THRESHOLD:
            turning_until = b.t + TURN_SETTLE_S
        if b.t <= turning_until:
            out.add(b.t)
    return out


def _phase(errors: list[float]) -> dict[str, float]:
    return {"rms": _rms(errors), "max": max(errors, default=math.nan), "samples": len(errors)}


def _rms(v: list[float]) -> float:
    return math.sqrt(sum(x * x for x in v) / len(v)) if v else math.nan


def compute_metrics(res: BenchResult) -> dict[str, Any]:
    """Per-follower slot error RMS/max (along, cross, vertical, total), the total's RMS/max in
    straight flight and in the leader's turns (:func:`turn_times`), time in each mode,
    formation losses; minimum separation; collision-avoidance activations; real-time factor."""
    sc = res.scenario
    by_ac: dict[int, list[Sample]] = defaultdict(list)
    for s in res.samples:
        by_ac[s.aircraft].append(s)
    followers: dict[str, Any] = {}
    threshold = loss_threshold(sc.spacing)
    turning = turn_times(res.samples, res.leader_id)
    for i, ss in sorted(by_ac.items()):
        name = res.names[i]
        modes: defaultdict[str, int] = defaultdict(int)
        for s in ss:
            modes[s.mode] += 1
        ca = sum(1 for a, b in itertools.pairwise(ss)
                 if b.module in ("collision_avoidance", "blend")
                 and a.module not in ("collision_avoidance", "blend"))
        entry: dict[str, Any] = {
            "aircraft_id": i,
            "mode_percent": {m: round(100.0 * modes.get(m, 0) / len(ss), 2) for m in MODES},
            "collision_avoidance_activations": ca,
        }
        if i == res.leader_id:
            entry["role"] = "leader"
            followers[name] = entry
            continue
        flown = [s for s in ss if s.t >= sc.join_s and not math.isnan(s.err_along)]
        along = [s.err_along for s in flown]
        cross = [s.err_cross for s in flown]
        up = [s.err_up for s in flown]
        total = [math.sqrt(a * a + c * c + u * u) for a, c, u in zip(along, cross, up,
                                                                    strict=True)]
        losses, out = 0, False
        for e in total:
            if e > threshold and not out:
                losses += 1
            out = e > threshold
        entry.update({
            "role": "follower",
            "slot_error_rms": {"along": _rms(along), "cross": _rms(cross), "up": _rms(up),
                               "total": _rms(total)},
            "slot_error_max": {"along": max(map(abs, along), default=math.nan),
                               "cross": max(map(abs, cross), default=math.nan),
                               "up": max(map(abs, up), default=math.nan),
                               "total": max(total, default=math.nan)},
            "phases": {
                "straight": _phase([e for s, e in zip(flown, total, strict=True)
                                    if s.t not in turning]),
                "turn": _phase([e for s, e in zip(flown, total, strict=True) if s.t in turning]),
            },
            "formation_losses": losses,
            "time_out_of_formation_percent": round(
                100.0 * sum(1 for e in total if e > threshold) / max(len(total), 1), 2),
        })
        followers[name] = entry
    # minimum separation between any two aircraft, over the whole run
    by_t: dict[float, list[Sample]] = defaultdict(list)
    for s in res.samples:
        by_t[s.t].append(s)
    min_sep, min_at, min_pair = math.inf, 0.0, ("", "")
    for t, ss in by_t.items():
        for a in range(len(ss)):
            for b in range(a + 1, len(ss)):
                d = math.dist((ss[a].x, ss[a].y, ss[a].z), (ss[b].x, ss[b].y, ss[b].z))
                if d < min_sep:
                    min_sep, min_at = d, t
                    min_pair = (res.names[ss[a].aircraft], res.names[ss[b].aircraft])
    return {
        "scenario": sc.name,
        "algorithm": res.algorithm,
        "duration_s": sc.duration_s,
        "join_s": sc.join_s,
        "link": {"latency_s": sc.latency_s, "jitter_s": sc.jitter_s, "loss": sc.loss},
        "loss_threshold_m": threshold,
        "aircraft": followers,
        "min_separation_m": min_sep,
        "min_separation_at_s": min_at,
        "min_separation_pair": list(min_pair),
        "emergency_space_m": sc.emergency_space,
        "real_time_factor": sc.duration_s / res.wall_s if res.wall_s > 0 else math.inf,
        "wall_s": res.wall_s,
        "radio": res.radio,
        "supervisor_counters": {res.names[i]: {k: v for k, v in c.items() if v}
                                for i, c in res.supervisor_counters.items()},
    }


def write_outputs(res: BenchResult, metrics: dict[str, Any], out: Path) -> list[Path]:
    """Write metrics.json and trajectories.csv into ``out``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    mpath = out / "metrics.json"
    mpath.write_text(json.dumps(metrics, indent=2, default=float) + "\n")
    tpath = out / "trajectories.csv"
    with tpath.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "aircraft", "name", "east_m", "north_m", "up_m", "course_deg",
                    "speed_mps", "mode", "module", "err_along_m", "err_cross_m", "err_up_m"])
        for s in res.samples:
            w.writerow([f"{s.t:.2f}", s.aircraft, res.names[s.aircraft], f"{s.x:.2f}",
                        f"{s.y:.2f}", f"{s.z:.2f}", f"{math.degrees(s.course):.2f}",
                        f"{s.speed:.2f}", s.mode, s.module, f"{s.err_along:.2f}",
                        f"{s.err_cross:.2f}", f"{s.err_up:.2f}"])
    return [mpath, tpath]


def summary_table(metrics: dict[str, Any]) -> str:
    """A one-screen summary of a run."""
    lines = [f"scenario {metrics['scenario']} · algorithm {metrics['algorithm']} · "
             f"{metrics['duration_s']:.0f} s · link {metrics['link']['latency_s']:g} s "
             f"· real-time factor {metrics['real_time_factor']:.1f}x",
             f"{'aircraft':<10}{'role':<10}{'RMS along':>10}{'cross':>8}{'up':>8}{'total':>8}"
             f"{'straight':>9}{'turn':>6}{'max':>8}{'losses':>8}{'maintain%':>10}{'sync%':>7}"
             f"{'CA':>4}"]
    for name, a in metrics["aircraft"].items():
        if a["role"] == "leader":
            lines.append(f"{name:<10}{'leader':<10}{'':>10}{'':>8}{'':>8}{'':>8}{'':>9}{'':>6}"
                         f"{'':>8}{'':>8}{'':>10}{'':>7}"
                         f"{a['collision_avoidance_activations']:>4}")
            continue
        r, m = a["slot_error_rms"], a["slot_error_max"]
        ph = a["phases"]
        lines.append(f"{name:<10}{'follower':<10}{r['along']:>10.1f}{r['cross']:>8.1f}"
                     f"{r['up']:>8.1f}{r['total']:>8.1f}{ph['straight']['rms']:>9.1f}"
                     f"{ph['turn']['rms']:>6.1f}{m['total']:>8.1f}"
                     f"{a['formation_losses']:>8}{a['mode_percent']['maintain']:>10.1f}"
                     f"{a['mode_percent']['synchronization']:>7.1f}"
                     f"{a['collision_avoidance_activations']:>4}")
    lines.append("RMS in m after the join; straight / turn: RMS in straight flight and in the "
                 "leader's turns")
    lines.append(f"minimum separation {metrics['min_separation_m']:.1f} m "
                 f"({' / '.join(metrics['min_separation_pair'])} at "
                 f"{metrics['min_separation_at_s']:.0f} s; emergency space "
                 f"{metrics['emergency_space_m']:g} m)")
    return "\n".join(lines)
