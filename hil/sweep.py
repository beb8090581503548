"""Variants of one scenario over seeds and wind directions, and a table that cannot flatter.

One flight proves little: ``hil-bench compare SCENARIO --seeds 5 --wind-from 0,90,180,270``
flies every seed in every wind direction with both algorithms and reports, per flight and
as the worst over all of them, what a formation claim must hold to: slot error in straight
flight and in turns of the worse follower, formation losses, the closest approach after the
join against emergency space, formation splits and how long after the radio came back the
fleet was one formation again. Pure functions apart from :func:`fly_variants`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from hil.scenario import Scenario


def parse_seeds(text: str, base: int) -> list[int]:
    """``"5"``: five seeds from the scenario's own; ``"1,4,9"``: those seeds."""
    text = text.strip()
    try:
        if "," not in text:
            n = int(text)
            if not 1 <= n <= 1000:
                raise ValueError
            return [base + k for k in range(n)]
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--seeds {text!r}: give a count (1-1000) or a list like 1,4,9") \
            from None


def parse_directions(text: str) -> list[float]:
    """``"0,90,180,270"`` (degrees the wind blows from) or ``"8"`` (eight evenly)."""
    text = text.strip()
    try:
        if "," not in text:
            n = int(text)
            if not 1 <= n <= 72:
                raise ValueError
            return [360.0 * k / n for k in range(n)]
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"--wind-from {text!r}: give a count (1-72) or directions in degrees "
                         "like 0,90,180") from None
    if not all(0.0 <= d <= 360.0 for d in out):
        raise ValueError(f"--wind-from {text!r}: directions must be in [0, 360] degrees")
    return out


def _rotate(north: float, east: float, delta: float) -> tuple[float, float]:
    r = math.hypot(north, east)
    b = math.atan2(east, north) + delta
    return r * math.cos(b), r * math.sin(b)


def with_wind_from(sc: Scenario, from_deg: float) -> Scenario:
    """``sc`` with its whole wind schedule turned so that its steady wind blows from
    ``from_deg`` (changes keep their direction relative to it). A scenario in still air
    gets no wind (nothing to turn)."""
    n, e, d = sc.wind_ned
    if math.hypot(n, e) < 1e-9:
        return sc
    base_from = math.atan2(-e, -n)
    delta = math.radians(from_deg) - base_from
    n2, e2 = _rotate(n, e, delta)
    changes = []
    for c in sc.wind_changes:
        cn, ce = _rotate(c.north, c.east, delta)
        changes.append(replace(c, north=cn, east=ce))
    return sc.with_(wind_ned=(n2, e2, d), wind_changes=tuple(changes),
                    name=f"{sc.name}-from{from_deg:03.0f}")


@dataclass(frozen=True, slots=True)
class Variant:
    """One flight of a sweep."""

    scenario: Scenario
    seed: int
    wind_from: float | None
    algorithm: str
    out: Path


def variants(sc: Scenario, seeds: Sequence[int], directions: Sequence[float | None],
             algorithms: Sequence[str], out: Path) -> list[Variant]:
    """Every seed x direction x algorithm, each with its own output directory."""
    res = []
    for d in directions:
        base = sc if d is None else with_wind_from(sc, d)
        for s in seeds:
            for a in algorithms:
                tag = f"seed{s}" + ("" if d is None else f"-from{d:03.0f}")
                res.append(Variant(base.with_(seed=s), s, d, a, out / tag / a))
    return res


def _fly_one(v: Variant, plots: bool) -> dict[str, Any]:
    from hil.cli.cmd_fly import fly_scenario

    return fly_scenario(v.scenario, v.out, algorithm=v.algorithm, plots=plots, quiet=True)


def fly_variants(vs: Sequence[Variant], *, plots: bool = False,
                 workers: int | None = None) -> list[dict[str, Any]]:
    """Fly every variant (a process per core) and return their metrics, in order."""
    n = workers or min(len(vs), os.cpu_count() or 1)
    if n <= 1:
        return [_fly_one(v, plots) for v in vs]
    with ProcessPoolExecutor(max_workers=n) as pool:
        return list(pool.map(_fly_one, vs, [plots] * len(vs)))


def radio_back_at(sc: Scenario, t: float) -> float | None:
    """The end of the last radio outage (blackout or a silenced leader) before ``t``."""
    ends = [f.until_s for f in sc.faults if f.kind in ("blackout", "leader_lost")
            and math.isfinite(f.until_s) and f.until_s <= t]
    return max(ends) if ends else None


def row(v: Variant, m: dict[str, Any]) -> dict[str, Any]:
    """The figures of one flight that the claims are judged by (worst follower).

    An aircraft whose supervisor the scenario kills for good is lost: its formation loss
    counts, but its slot error (it flies its autopilot's own way) would hide the others'."""
    dead = {f.aircraft for f in v.scenario.faults
            if f.kind == "kill_supervisor" and math.isinf(f.until_s)}
    followers = [a for a in m["aircraft"].values()
                 if "phases" in a and a.get("aircraft_id") not in dead]

    def worst(get: Any) -> float:
        vals = [get(a) for a in followers]
        vals = [x for x in vals if x is not None and math.isfinite(x)]
        return max(vals) if vals else math.nan

    merged_after = []
    for ep in m["splits"]["list"]:
        if ep["remerge_s"] is None:
            merged_after.append(math.inf)
            continue
        end = ep["start_s"] + ep["remerge_s"]
        back = radio_back_at(v.scenario, end)
        merged_after.append(end - back if back is not None else ep["remerge_s"])
    return {
        "seed": v.seed, "wind_from": v.wind_from, "algorithm": v.algorithm,
        "straight_rms": worst(lambda a: a["phases"]["straight"]["rms"]),
        "turn_rms": worst(lambda a: a["phases"]["turn"]["rms"]),
        "max": worst(lambda a: a["slot_error_max"]["total"]),
        "losses": sum(a.get("formation_losses", 0) for a in m["aircraft"].values()),
        "min_sep": m["min_separation_m"],
        "min_sep_after_join": m["min_separation_after_join_m"],
        "splits": m["splits"]["episodes"],
        "one_formation_after_s": max(merged_after) if merged_after else None,
    }


def table(sc: Scenario, rows: list[dict[str, Any]]) -> str:
    """One line per flight, then the worst of each algorithm over all of them."""
    head = (f"{'algorithm':<20}{'seed':>5}{'wind':>6}{'straight':>10}{'turn':>7}{'max':>7}"
            f"{'losses':>8}{'min sep':>9}{'after join':>11}{'splits':>7}{'merged':>8}")
    lines = [f"scenario {sc.name} · {len(rows)} flights · worst follower's RMS (m); "
             f"emergency space {sc.emergency_space:g} m; merged: s after the radio "
             "came back until one formation", head]

    def fmt(r: dict[str, Any], label: str, seed: str, wind: str) -> str:
        merged = r["one_formation_after_s"]
        ms = "-" if merged is None else ("never" if math.isinf(merged) else f"{merged:.1f}")
        return (f"{label:<20}{seed:>5}{wind:>6}{r['straight_rms']:>10.1f}{r['turn_rms']:>7.1f}"
                f"{r['max']:>7.1f}{r['losses']:>8}{r['min_sep']:>9.1f}"
                f"{r['min_sep_after_join']:>11.1f}{r['splits']:>7}{ms:>8}")

    for r in rows:
        lines.append(fmt(r, r["algorithm"], str(r["seed"]),
                         "-" if r["wind_from"] is None else f"{r['wind_from']:.0f}"))
    for algo in dict.fromkeys(r["algorithm"] for r in rows):
        rs = [r for r in rows if r["algorithm"] == algo]
        merged = [r["one_formation_after_s"] for r in rs if r["one_formation_after_s"] is not None]
        w = {
            "straight_rms": _nanmax(r["straight_rms"] for r in rs),
            "turn_rms": _nanmax(r["turn_rms"] for r in rs),
            "max": _nanmax(r["max"] for r in rs),
            "losses": sum(r["losses"] for r in rs),
            "min_sep": min(r["min_sep"] for r in rs),
            "min_sep_after_join": min(r["min_sep_after_join"] for r in rs),
            "splits": sum(r["splits"] for r in rs),
            "one_formation_after_s": max(merged) if merged else None,
        }
        lines.append(fmt(w, f"{algo} (worst)", "all", "all"))
    return "\n".join(lines)


def _nanmax(vals: Any) -> float:
    v = [x for x in vals if math.isfinite(x)]
    return max(v) if v else math.nan


__all__ = ["Variant", "fly_variants", "parse_directions", "parse_seeds", "row",
           "table", "variants", "with_wind_from"]
