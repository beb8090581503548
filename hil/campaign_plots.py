"""Plots of a campaign: where its failures are, at a glance.

``min_separation.png``: a histogram of the closest approach after the join, emergency space
marked; ``separation_vs_FACTOR.png``: the closest approach against each numeric factor the
campaign varied (wind, latency, ...), failed runs in red, so a threshold shows as a red
cluster. Matplotlib's Agg backend: no display needed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from hil.campaign_report import failures


def _numeric_factors(rows: list[dict[str, Any]]) -> list[str]:
    keys: dict[str, set[float]] = {}
    for r in rows:
        for k, v in r.get("values", {}).items():
            if isinstance(v, int | float) and not isinstance(v, bool) and k != "seed":
                keys.setdefault(k, set()).add(float(v))
    return sorted(k for k, vs in keys.items() if len(vs) > 1)


def write_campaign_plots(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Write the histogram and one scatter per numeric varied factor into ``out``; returns
    the paths (none without a flown run)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    seps = [float(r["row"]["min_sep_after_join"]) for r in ok]
    finite = [(r, s) for r, s in zip(ok, seps, strict=True) if math.isfinite(s)]
    if not finite:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    emergency = min(float(r.get("emergency_space", 10.0)) for r in ok)
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.hist([s for _, s in finite], bins=max(5, min(50, len(finite) // 5)), color="#3070d0")
    ax.axvline(emergency, color="#d03030", ls="--", label=f"emergency space {emergency:g} m")
    ax.set_xlabel("minimum separation after the join (m)")
    ax.set_ylabel("runs")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(out / "min_separation.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    for key in _numeric_factors(ok):
        fig, ax = plt.subplots(figsize=(7, 4))
        for failed, colour, label in ((False, "#3070d0", "no failure"),
                                      (True, "#d03030", "failed")):
            pts = [(r["values"][key], s) for r, s in finite
                   if key in r["values"] and bool(failures(r)) is failed]
            if pts:
                ax.scatter([p[0] for p in pts], [p[1] for p in pts], s=12, c=colour,
                           label=label)
        ax.axhline(emergency, color="#d03030", ls="--", lw=0.8)
        ax.set_xlabel(key)
        ax.set_ylabel("minimum separation after the join (m)")
        ax.legend()
        ax.grid(alpha=0.3)
        fig.tight_layout()
        safe = key.replace("[", "").replace("]", "").replace(".", "_")
        paths.append(out / f"separation_vs_{safe}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


__all__ = ["write_campaign_plots"]
