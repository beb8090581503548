"""Plots of a bench run: ground tracks (thesis Figures 8.6/8.7), slot error over time, and a
mode timeline (Figure 8.3). Matplotlib's Agg backend: no display needed."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from hil.bench import BenchResult, Sample

MODE_COLOURS = {"unattended": "#bbbbbb", "synchronization": "#f0a030", "maintain": "#30a050",
                "collision_avoidance": "#d03030", "navigation": "#3070d0",
                "failsafe": "#8040a0"}


def write_plots(res: BenchResult, out: Path) -> list[Path]:
    """Write ground_tracks.png, slot_error.png and modes.png into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    by_ac: dict[int, list[Sample]] = defaultdict(list)
    for s in res.samples:
        by_ac[s.aircraft].append(s)
    paths = []
    title = f"{res.scenario.name} · {res.algorithm} · link {res.scenario.latency_s:g} s"

    fig, ax = plt.subplots(figsize=(8, 7))
    for i, ss in sorted(by_ac.items()):
        label = f"{res.names[i]}" + (" (leader)" if i == res.leader_id else "")
        ax.plot([s.x for s in ss], [s.y for s in ss], lw=1.2, label=label)
        ax.plot(ss[0].x, ss[0].y, "o", ms=4, color=ax.lines[-1].get_color())
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(f"Ground tracks · {title}")
    p = out / "ground_tracks.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, ss in sorted(by_ac.items()):
        if i == res.leader_id:
            continue
        t = [s.t for s in ss]
        for ax, key, name in zip(axes, ("err_along", "err_cross", "err_up"),
                                 ("along (m)", "cross (m)", "up (m)"), strict=True):
            ax.plot(t, [getattr(s, key) for s in ss], lw=1, label=res.names[i])
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
    axes[0].legend()
    axes[0].set_title(f"Slot error vs the true leader · {title}")
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        ax.axvline(res.scenario.join_s, color="k", lw=0.6, ls=":")
    p = out / "slot_error.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)

    fig, ax = plt.subplots(figsize=(9, 0.6 * len(by_ac) + 1.5))
    for row, (_, ss) in enumerate(sorted(by_ac.items())):
        start = 0
        for k in range(1, len(ss) + 1):
            if k == len(ss) or ss[k].mode != ss[start].mode:
                end_t = ss[k - 1].t if k == len(ss) else ss[k].t
                ax.barh(row, end_t - ss[start].t, left=ss[start].t, height=0.6,
                        color=MODE_COLOURS.get(ss[start].mode, "k"))
                start = k
    ax.set_yticks(range(len(by_ac)), [res.names[i] for i in sorted(by_ac)])
    ax.set_xlabel("time (s)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in MODE_COLOURS.values()]
    ax.legend(handles, list(MODE_COLOURS), ncol=3, fontsize=8, loc="upper center",
              bbox_to_anchor=(0.5, -0.35))
    ax.set_title(f"Mode timeline · {title}")
    p = out / "modes.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths.append(p)
    return paths
