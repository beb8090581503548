"""``hil-bench campaign``: fly a campaign of randomised scenarios and summarise its failures.

The spec format is in ``hil.campaign`` and ``docs/bench-scenarios.md``; running, resuming
and the results log in ``hil.campaign_run``; executors in ``hil.executors``; the summary in
``hil.campaign_report``. This module only wires them to the command line and shows progress
(the one place the wall clock is read).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign", help="fly N randomised variants of a scenario and report failure rates",
        description="Draw runs = N scenarios from SPEC (a base scenario and distributions "
                    "over its keys, reproducible from the campaign's seed), fly them on a "
                    "local process pool (default) or a Ray cluster, append one row per run "
                    "to DIR/results.jsonl as it finishes (rerun the same command to resume: "
                    "finished runs are skipped), and print and write a summary (DIR/"
                    "summary.txt, summary.json) with failure rates and the worst runs, each "
                    "with the hil-bench fly command that flies it again.")
    p.add_argument("spec", help="campaign spec (TOML, or a shipped campaign's name); "
                                "'report DIR': summarise a campaign directory again; "
                                "'compare DIR DIR...': campaigns side by side")
    p.add_argument("dirs", nargs="*", metavar="DIR",
                   help="with report or compare: campaign directories")
    p.add_argument("--out", "-o", help="campaign directory (default: out/campaign-NAME)")
    p.add_argument("--workers", "-j", type=int, help="local pool: processes (default: cores)")
    p.add_argument("--ray", metavar="auto|HOST:PORT",
                   help="fly on a Ray cluster (needs the 'ray' extra): auto is the one "
                        "'ray start' runs here (or RAY_ADDRESS names), else one started for "
                        "the campaign; HOST:PORT a cluster's head (its port is probed first)")
    p.add_argument("--batch", type=int, default=0,
                   help="Ray: runs per Ray task (default: chosen from runs and CPUs)")
    p.add_argument("--serial", action="store_true", help="fly in this process, one by one")
    p.add_argument("--keep-logs", action="store_true",
                   help="keep each run's CAN logs and trajectories (default: metrics only)")
    p.add_argument("--retry-errors", action="store_true",
                   help="on a resume, fly again the runs that raised")
    p.add_argument("--no-plots", action="store_true", help="skip the summary's PNG plots")
    p.add_argument("--worst", type=int, default=5, help="worst runs listed (default: 5)")
    p.set_defaults(func=run)


def progress_line(done: int, total: int, new: int, errors: int, elapsed_s: float) -> str:
    """A bar of ``done/total`` with the rate of the runs flown in this session (a resume's
    skipped runs do not count) and the time left at that rate."""
    rate = new / elapsed_s if elapsed_s > 0 and new else 0.0
    eta = "-"
    if rate:
        left = (total - done) / rate
        eta = f"{int(left // 3600)}h{int(left % 3600 // 60):02d}m{int(left % 60):02d}s"
    n = int(30 * done / total) if total else 30
    return (f"[{'#' * n}{'.' * (30 - n)}] {done}/{total} runs ({errors} raised) "
            f"{3600 * rate:.0f} runs/h, ETA {eta}")


def write_report(rows: list[dict[str, Any]], out: Path, name: str, worst: int,
                 plots: bool = True) -> str:
    """Summarise ``rows`` into ``out``/summary.txt and summary.json (and the plots of
    ``hil.campaign_plots``); returns the text."""
    from hil.campaign_report import summarise, text

    summary = summarise(rows, out, worst)
    report = text(summary, name)
    if plots:
        from hil.campaign_plots import write_campaign_plots

        written = write_campaign_plots(rows, out)
        if written:
            report += "\nplots: " + ", ".join(p.name for p in written)
    (out / "summary.txt").write_text(report + "\n", encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n",
                                      encoding="utf-8")
    return report


def _load_dir(d: str) -> tuple[str, list[dict[str, Any]], Path]:
    from hil.campaign_run import STATE_FILE, read_results
    from hil.errors import CampaignError

    out = Path(d)
    state = out / STATE_FILE
    if not state.is_file():
        raise CampaignError(f"{out}: not a campaign directory (no {STATE_FILE})")
    name = json.loads(state.read_text(encoding="utf-8")).get("name", out.name)
    return str(name), read_results(out), out


def report(args: argparse.Namespace) -> int:
    """``hil-bench campaign report DIR``: the summary of what DIR holds, flying nothing."""
    from hil.errors import CampaignError

    if len(args.dirs) != 1:
        raise CampaignError("campaign report: give one campaign directory DIR")
    name, rows, out = _load_dir(args.dirs[0])
    print(write_report(rows, out, name, args.worst, not args.no_plots))
    return 0


def compare(args: argparse.Namespace) -> int:
    """``hil-bench campaign compare A B``: two or more campaigns side by side."""
    from hil.campaign_report import compare_text, summarise
    from hil.errors import CampaignError

    if len(args.dirs) < 2:
        raise CampaignError("campaign compare: give two or more campaign directories")
    named: list[tuple[str, dict[str, Any]]] = []
    for d in args.dirs:
        name, rows, out = _load_dir(d)
        named.append((name if name not in (n for n, _ in named) else str(out),
                      summarise(rows, out, args.worst)))
    print(compare_text(named))
    return 0


def run(args: argparse.Namespace) -> int:
    from hil.campaign import load_spec, resolve_campaign
    from hil.campaign_run import run_campaign
    from hil.errors import CampaignError
    from hil.executors import make_executor

    if args.spec == "report":
        return report(args)
    if args.spec == "compare":
        return compare(args)
    if args.dirs:
        raise CampaignError(f"{args.dirs[0]}: unexpected argument (the directory is --out "
                            "DIR)", args.spec)
    spec = load_spec(resolve_campaign(args.spec))
    out = Path(args.out) if args.out else Path("out") / f"campaign-{spec.name}"
    if args.ray and args.serial:
        raise CampaignError("--ray and --serial: give one", args.spec)
    backend = "ray" if args.ray else "serial" if args.serial else "local"
    t0 = time.monotonic()
    state = {"new": 0, "errors": 0}

    def on_row(row: dict[str, Any], done: int, total: int) -> None:
        state["new"] += 1
        state["errors"] += row.get("status") not in ("ok", "refused")
        line = progress_line(done, total, state["new"], state["errors"], time.monotonic() - t0)
        sys.stderr.write(f"\r{spec.name}: {line}   ")
        sys.stderr.flush()

    with make_executor(backend, workers=args.workers, ray_address=args.ray,
                       batch=args.batch) as ex:
        print(f"campaign {spec.name}: {spec.runs} runs of {spec.scenario_path.name} on "
              f"{ex.name} ({ex.workers} workers) into {out}/", file=sys.stderr)
        rows = run_campaign(spec, out, ex, keep_logs=args.keep_logs,
                            retry_errors=args.retry_errors, on_row=on_row)
    elapsed = time.monotonic() - t0
    if state["new"]:
        sys.stderr.write(f"\n{state['new']} runs flown in {elapsed:.1f} s "
                         f"({3600 * state['new'] / elapsed:.0f} runs/h)\n")
    print(write_report(rows, out, spec.name, args.worst, not args.no_plots))
    return 0
