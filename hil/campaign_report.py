"""A campaign's summary: how often the formation failed over the runs, and the worst runs.

A run fails when a formation was lost, when two aircraft came closer than emergency space
after the join, or when the fleet split. Rates carry a 95 % Wilson interval (honest with
few runs and with zero failures); each algorithm flown gets its own line; the worst runs
(closest approach first) are listed with the command that flies each again. Percentiles
(p50/p95/p99/max) of the worst follower's RMS, of the closest approach and of the re-form
time: how long after the radio came back (``hil.sweep.row``'s ``one_formation_after_s``, the
worst split of a run) the fleet was one formation again, over the runs that split, a run
that never re-formed counting as infinite (so p99 or max reads "never", not a flattering
figure from the runs that did). Pure functions over the rows of ``results.jsonl``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from hil.campaign_run import reproduce_command

#: failure kinds: name, test on a results row
FAILURES: dict[str, Any] = {
    "formation loss": lambda r, es: r["losses"] > 0,
    "below emergency space": lambda r, es: _num(r["min_sep_after_join"]) < es,
    "split": lambda r, es: r["splits"] > 0,
}


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a rate of ``k`` in ``n``."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def failures(row: dict[str, Any]) -> list[str]:
    """The failure kinds of one finished run."""
    es = float(row.get("emergency_space", 10.0))
    return [name for name, test in FAILURES.items() if test(row["row"], es)]


def _pct(values: list[float], q: float, keep_inf: bool = False) -> float:
    """The nearest-rank ``q`` quantile of ``values``, NaN left out (and infinities too
    unless ``keep_inf``); NaN if none is left."""
    v = sorted(x for x in values if math.isfinite(x) or (keep_inf and not math.isnan(x)))
    if not v:
        return math.nan
    return v[min(len(v) - 1, max(0, math.ceil(q * len(v)) - 1))]


def reform_times(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Re-form times (s) over the runs that split: how many split, how many never
    re-formed, and p50/p95/p99/max with never-re-formed runs as infinite."""
    vals = [_num(r["row"].get("one_formation_after_s")) for r in rows
            if r["row"].get("one_formation_after_s") is not None]
    out: dict[str, Any] = {q: _pct(vals, f, keep_inf=True)
                           for q, f in (("p50", 0.5), ("p95", 0.95), ("p99", 0.99), ("max", 1.0))}
    out.update(runs=len(vals), never=sum(1 for v in vals if math.isinf(v)))
    return out


def _secs(v: float) -> str:
    return "never" if math.isinf(v) else "-" if math.isnan(v) else f"{v:.1f}"


def summarise(rows: list[dict[str, Any]], out: Path, worst: int = 5) -> dict[str, Any]:
    """The summary as data: counts, failure rates with intervals per algorithm, percentiles
    of the worst follower's RMS, of the closest approach and of the re-form time
    (:func:`reform_times`), the worst and the errored runs with their reproducer commands."""
    ok = [r for r in rows if r.get("status") == "ok"]
    # refused before flight: the drawn conditions are ones the formation is not flown in
    # (hil.preflight, as 'supervisor formation check' refuses them on the aircraft); counted
    # apart, neither a failure of the flight nor a broken run
    refused = [r for r in rows if r.get("status") == "refused"]
    errors = [r for r in rows if r.get("status") not in ("ok", "refused")]
    groups: dict[str, list[dict[str, Any]]] = {"all": ok}
    algos = sorted({r["row"]["algorithm"] for r in ok})
    if len(algos) > 1:
        for a in algos:
            groups[a] = [r for r in ok if r["row"]["algorithm"] == a]
    rates: dict[str, dict[str, Any]] = {}
    for g, rs in groups.items():
        n = len(rs)
        entry: dict[str, Any] = {"runs": n}
        for kind in [*FAILURES, "any"]:
            k = sum(1 for r in rs if (failures(r) if kind == "any" else kind in failures(r)))
            entry[kind] = {"count": k, "rate": k / n if n else math.nan,
                           "ci95": list(wilson(k, n))}
        rates[g] = entry
    dist = {}
    for key in ("straight_rms", "turn_rms", "min_sep_after_join"):
        vals = [_num(r["row"][key]) for r in ok]
        dist[key] = {"p50": _pct(vals, 0.5), "p95": _pct(vals, 0.95), "p99": _pct(vals, 0.99),
                     "max": _pct(vals, 1.0), "min": min((v for v in vals if math.isfinite(v)),
                                                        default=math.nan)}
    reform = reform_times(ok)
    by_factor = {key: breakdown(ok, key) for key in _varied(ok)}
    ranked = sorted(ok, key=lambda r: (-len(failures(r)), _num(r["row"]["min_sep_after_join"])))

    def brief(r: dict[str, Any]) -> dict[str, Any]:
        return {"run": r["run"], "name": r["name"], "values": r.get("values", {}),
                "reproduce": reproduce_command(r["scenario"],
                                               out / "runs" / r["name"] / "repro")}

    return {
        "runs": len(rows), "ok": len(ok), "refused": len(refused), "errors": len(errors),
        "rates": rates,
        "distributions": dist, "reform_s": reform, "by_factor": by_factor,
        "worst": [{**brief(r), "failures": failures(r),
                   "min_sep_after_join": r["row"]["min_sep_after_join"],
                   "losses": r["row"]["losses"], "splits": r["row"]["splits"]}
                  for r in ranked[:worst]],
        "errored": [{**brief(r), "error": r.get("error", "")} for r in errors[:worst]],
        "refusals": [{**brief(r), "reason": r.get("error", "")} for r in refused[:worst]],
    }


def _varied(rows: list[dict[str, Any]]) -> list[str]:
    """The factors that took more than one value over the runs (the flight seed aside)."""
    keys: dict[str, set[str]] = {}
    for r in rows:
        for k, v in r.get("values", {}).items():
            keys.setdefault(k, set()).add(repr(v))
    return sorted(k for k, vs in keys.items() if len(vs) > 1 and k != "seed")


def breakdown(rows: list[dict[str, Any]], key: str, bands: int = 4) -> list[dict[str, Any]]:
    """The any-failure rate by the value of one factor: numbers in ``bands`` bands of equal
    width over the drawn range, other values one group each."""
    vals = [r["values"].get(key) for r in rows]
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in vals)
    groups: dict[str, list[dict[str, Any]]] = {}
    if numeric and len({float(v) for v in vals}) > bands:
        lo, hi = min(vals), max(vals)
        width = (hi - lo) / bands or 1.0
        labels = [f"{lo + width * i:.3g} to {lo + width * (i + 1):.3g}" for i in range(bands)]
        for label in labels:  # bands in order, empty ones too
            groups[label] = []
        for r, v in zip(rows, vals, strict=True):
            groups[labels[min(bands - 1, int((v - lo) / width))]].append(r)
    else:
        for r, v in sorted(zip(rows, vals, strict=True), key=lambda rv: str(rv[1])):
            groups.setdefault(str(v), []).append(r)
    order = [g for g in groups if groups[g]]
    out = []
    for g in order:
        rs = groups[g]
        k = sum(1 for r in rs if failures(r))
        out.append({"band": g, "runs": len(rs), "failed": k, "rate": k / len(rs),
                    "ci95": list(wilson(k, len(rs)))})
    return out


def text(summary: dict[str, Any], name: str) -> str:
    """The summary as the lines ``hil-bench campaign`` prints and writes."""
    refused = summary.get("refused", 0)
    lines = [f"campaign {name}: {summary['runs']} runs, {summary['ok']} flown, "
             + (f"{refused} refused before flight (the formation is not flown in their drawn "
                "conditions), " if refused else "") + f"{summary['errors']} raised"]
    for g, e in summary["rates"].items():
        parts = []
        for kind in [*FAILURES, "any"]:
            f = e[kind]
            lo, hi = f["ci95"]
            parts.append(f"{kind} {f['count']}/{e['runs']} ({100 * f['rate']:.1f} %, 95 % CI "
                         f"{100 * lo:.1f}-{100 * hi:.1f})" if e["runs"] else f"{kind} -")
        lines.append(f"  {g}: " + "; ".join(parts))
    for key, d in summary["distributions"].items():
        lines.append(f"  {key} (m): p50 {d['p50']:.1f}, p95 {d['p95']:.1f}, p99 {d['p99']:.1f}, "
                     f"max {d['max']:.1f}, min {d['min']:.1f}")
    rf = summary.get("reform_s")
    if rf is not None:
        lines.append("  re-form after a split (s from the radio back): " + (
            f"{rf['runs']} of {summary['ok']} runs split, {rf['never']} never re-formed; "
            + ", ".join(f"{q} {_secs(rf[q])}" for q in ("p50", "p95", "p99", "max"))
            if rf["runs"] else "no run split"))
    for key, groups in summary.get("by_factor", {}).items():
        lines.append(f"  failed by {key}: " + "; ".join(
            f"{g['band']} {g['failed']}/{g['runs']}" for g in groups))
    if summary["worst"]:
        lines.append("worst runs (failures first, then closest approach after the join):")
        for w in summary["worst"]:
            lines.append(f"  {w['name']}: {', '.join(w['failures']) or 'no failure'}; min sep "
                         f"{_num(w['min_sep_after_join']):.1f} m, losses {w['losses']}, "
                         f"splits {w['splits']}")
            lines.append(f"    {w['reproduce']}")
    if summary.get("refusals"):
        lines.append("runs refused before flight (the first; all in results.jsonl):")
        for w in summary["refusals"]:
            lines.append(f"  {w['name']}: {w['reason']}")
    if summary["errored"]:
        lines.append("runs that raised (traceback in results.jsonl):")
        for w in summary["errored"]:
            lines.append(f"  {w['name']}: {w['error']}")
            lines.append(f"    {w['reproduce']}")
    return "\n".join(lines)


def compare_text(named: list[tuple[str, dict[str, Any]]]) -> str:
    """Campaigns side by side (say thesis against predictive, or two versions): per group
    (all runs, each algorithm) the failure rates with their intervals, then the
    distributions."""
    width = max(24, *(len(n) + 2 for n, _ in named))
    lines = [f"{'':<34}" + "".join(f"{n:>{width}}" for n, _ in named)]
    groups = list(dict.fromkeys(g for _, s in named for g in s["rates"]))
    for g in groups:
        lines.append(f"{g}:")
        lines.append(f"  {'runs flown':<32}" + "".join(
            f"{s['rates'].get(g, {}).get('runs', 0):>{width}}" for _, s in named))
        for kind in [*FAILURES, "any"]:
            cells = []
            for _, s in named:
                e = s["rates"].get(g)
                if not e or not e["runs"]:
                    cells.append(f"{'-':>{width}}")
                    continue
                f = e[kind]
                lo, hi = f["ci95"]
                cell = f"{100 * f['rate']:.1f} % ({100 * lo:.1f}-{100 * hi:.1f})"
                cells.append(f"{cell:>{width}}")
            lines.append(f"  {kind:<32}" + "".join(cells))
    for key in ("straight_rms", "turn_rms", "min_sep_after_join"):
        for q in ("p50", "p95", "max") if key != "min_sep_after_join" else ("min", "p50"):
            lines.append(f"{key + ' ' + q + ' (m)':<34}" + "".join(
                f"{s['distributions'][key][q]:>{width}.1f}" for _, s in named))
    for q in ("p50", "p95", "max"):
        lines.append(f"{'re-form ' + q + ' (s)':<34}" + "".join(
            f"{_secs(s.get('reform_s', {}).get(q, math.nan)):>{width}}" for _, s in named))
    return "\n".join(lines)


__all__ = ["FAILURES", "breakdown", "compare_text", "failures", "reform_times", "summarise",
           "text", "wilson"]
