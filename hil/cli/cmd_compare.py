"""``hil-bench compare``: the same scenario with the thesis and predictive algorithms."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from hil.cli.cmd_fly import fly


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="fly a scenario with both formation algorithms and compare",
        description="Fly SCENARIO twice, with the thesis baseline and the predictive default, "
                    "and print both metric sets per follower with their ratios "
                    "(thesis / predictive: above 1 means predictive is better).")
    p.add_argument("scenario")
    p.add_argument("--out", "-o", default="out",
                   help="output directory (default: out/NAME-compare)")
    p.add_argument("--fdm", choices=("jsbsim", "pointmass"))
    p.add_argument("--duration", type=float)
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--seeds", metavar="N|S,S,...",
                   help="fly N seeds from the scenario's own (or the seeds listed), in a "
                        "process per core, and print one line per flight and the worst")
    p.add_argument("--wind-from", metavar="N|DEG,DEG,...",
                   help="also turn the scenario's wind to blow from each of these "
                        "directions (degrees), or from N evenly spaced ones")
    p.add_argument("--intent", action="store_true",
                   help="compare the predictive algorithm without and with the leader's "
                        "announced intent (the scenario's [leader] intent, 'on' if it is "
                        "'off') instead of thesis and predictive")
    p.add_argument("--algorithms", default="thesis,predictive", metavar="A,B",
                   help="with --seeds/--wind-from: which algorithms (default: both)")
    p.set_defaults(func=run)


def compare_table(th: dict, pr: dict, labels: tuple[str, str] = ("thesis", "predictive")
                  ) -> str:
    """Both metric sets side by side, per follower, with first/second ratios."""
    rows = [f"scenario {pr['scenario']} · link {pr['link']['latency_s']:g} s",
            f"{'follower':<9}{'metric':<22}{labels[0]:>10}{labels[1]:>12}{'ratio':>8}"]
    for name, a in pr["aircraft"].items():
        if a["role"] != "follower" or "slot_error_rms" not in a:
            continue
        b = th["aircraft"][name]
        for label, get in (
            ("RMS along (m)", lambda x: x["slot_error_rms"]["along"]),
            ("RMS cross (m)", lambda x: x["slot_error_rms"]["cross"]),
            ("RMS up (m)", lambda x: x["slot_error_rms"]["up"]),
            ("RMS total (m)", lambda x: x["slot_error_rms"]["total"]),
            ("RMS straight (m)", lambda x: x["phases"]["straight"]["rms"]),
            ("RMS in turns (m)", lambda x: x["phases"]["turn"]["rms"]),
            ("max total (m)", lambda x: x["slot_error_max"]["total"]),
            ("formation losses", lambda x: x["formation_losses"]),
            ("out of formation %", lambda x: x["time_out_of_formation_percent"]),
            ("time as leader (s)", lambda x: x.get("time_as_leader_s", 0.0)),
            ("maintain %", lambda x: x["mode_percent"]["maintain"]),
        ):
            t, p = float(get(b)), float(get(a))
            ratio = t / p if p and math.isfinite(p) and math.isfinite(t) else math.nan
            rows.append(f"{name:<9}{label:<22}{t:>10.1f}{p:>12.1f}{ratio:>8.1f}")
    for label, get in (
        ("min separation (m)", lambda x: x["min_separation_m"]),
        ("min sep. after join (m)", lambda x: x["min_separation_after_join_m"]),
        ("formation splits", lambda x: x["splits"]["episodes"]),
        ("time split (s)", lambda x: x["splits"]["time_split_s"]),
        ("worst re-merge (s)", lambda x: x["splits"]["worst_remerge_s"]),
    ):
        t, p = get(th), get(pr)
        t, p = (math.nan if t is None else float(t)), (math.nan if p is None else float(p))
        ratio = t / p if p and math.isfinite(p) and math.isfinite(t) else math.nan
        rows.append(f"{'all':<9}{label:<22}{t:>10.1f}{p:>12.1f}{ratio:>8.1f}")
    return "\n".join(rows)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.out == "out":
        from hil.scenario import resolve_scenario

        out = out / f"{resolve_scenario(args.scenario).stem}-compare"
    if args.seeds or args.wind_from:
        return run_sweep(args, out)
    if args.intent:
        return run_intent(args, out)
    th = fly(args.scenario, out / "thesis", algorithm="thesis", fdm=args.fdm,
             duration=args.duration, plots=not args.no_plots)
    pr = fly(args.scenario, out / "predictive", algorithm="predictive", fdm=args.fdm,
             duration=args.duration, plots=not args.no_plots)
    table = compare_table(th, pr)
    (out / "compare.json").write_text(json.dumps({"thesis": th, "predictive": pr}, indent=2,
                                                 default=float) + "\n")
    print(table)
    return 0


def run_intent(args: argparse.Namespace, out: Path) -> int:
    """``--intent``: predictive without the leader's intent, then with it."""
    from hil.scenario import load_scenario

    mode = load_scenario(args.scenario).leader_intent
    mode = "on" if mode == "off" else mode
    off = fly(args.scenario, out / "no-intent", algorithm="predictive", fdm=args.fdm,
              duration=args.duration, plots=not args.no_plots, intent="off")
    on = fly(args.scenario, out / f"intent-{mode}", algorithm="predictive", fdm=args.fdm,
             duration=args.duration, plots=not args.no_plots, intent=mode)
    table = compare_table(off, on, ("no intent", f"intent {mode}"))
    (out / "compare.json").write_text(json.dumps({"no_intent": off, f"intent_{mode}": on},
                                                 indent=2, default=float) + "\n")
    print(table)
    return 0


def run_sweep(args: argparse.Namespace, out: Path) -> int:
    """``--seeds`` / ``--wind-from``: every seed in every wind direction, both algorithms."""
    from hil import sweep
    from hil.scenario import load_scenario

    sc = load_scenario(args.scenario)
    changes: dict[str, object] = {}
    if args.fdm:
        changes["fdm"] = args.fdm
    if args.duration:
        changes["duration_s"] = args.duration
    if changes:
        sc = sc.with_(**changes)
    try:
        seeds = sweep.parse_seeds(args.seeds, sc.seed) if args.seeds else [sc.seed]
        dirs: list[float | None] = (list(sweep.parse_directions(args.wind_from))
                                    if args.wind_from else [None])
    except ValueError as exc:
        print(f"hil-bench compare: {exc}", file=sys.stderr)
        return 2
    algos = [a.strip() for a in args.algorithms.split(",") if a.strip()]
    if not algos or any(a not in ("thesis", "predictive") for a in algos):
        print(f"hil-bench compare: --algorithms {args.algorithms!r}: thesis and/or "
              "predictive", file=sys.stderr)
        return 2
    vs = sweep.variants(sc, seeds, dirs, algos, out)
    print(f"flying {len(vs)} flights of {sc.name} ...", file=sys.stderr)
    metrics = sweep.fly_variants(vs, plots=not args.no_plots)
    rows = [sweep.row(v, m) for v, m in zip(vs, metrics, strict=True)]
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(rows, indent=2, default=float) + "\n")
    print(sweep.table(sc, rows))
    print(f"outputs in {out}/: sweep.json, and per flight seedN[-fromDDD]/ALGORITHM/")
    return 0
