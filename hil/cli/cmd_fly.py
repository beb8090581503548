"""``hil-bench fly``: fly one scenario in-process, lock-step, and write its outputs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hil.metrics import compute_metrics, summary_table, write_outputs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fly", help="fly a scenario on the bench and write metrics, logs and plots",
        description="Fly SCENARIO (a TOML file, or the name of a shipped one such as v3) with "
                    "JSBSim aircraft, each on its own virtual CAN bus with its autopilot node, "
                    "its supervisor and the radio link, lock-step and deterministic. Writes "
                    "metrics.json, trajectories.csv, one candump log per bus and PNG plots into "
                    "--out, and prints a summary table.")
    p.add_argument("scenario", help="scenario file or shipped scenario name")
    p.add_argument("--out", "-o", default="out", help="output directory (default: out/NAME)")
    p.add_argument("--algorithm", choices=("predictive", "thesis"),
                   help="override the scenario's formation algorithm")
    p.add_argument("--fdm", choices=("jsbsim", "pointmass"), help="override the flight model")
    p.add_argument("--duration", type=float, help="override the duration (s)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(func=run)


def progress_bar(label: str) -> object:
    """A one-line progress bar on stderr."""
    def show(frac: float) -> None:
        n = int(30 * frac)
        sys.stderr.write(f"\r{label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f} %")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()
    return show


def fly(scenario: str, out: Path, *, algorithm: str | None = None, fdm: str | None = None,
        duration: float | None = None, plots: bool = True, quiet: bool = False) -> dict:
    """Fly and write everything; returns the metrics."""
    from hil.bench import Bench
    from hil.scenario import load_scenario

    sc = load_scenario(scenario)
    changes: dict[str, object] = {}
    if fdm:
        changes["fdm"] = fdm
    if duration:
        changes["duration_s"] = duration
    if changes:
        sc = sc.with_(**changes)
    algo = algorithm or sc.algorithm
    with Bench(sc, algorithm=algo, log_dir=out) as bench:
        res = bench.run(None if quiet else progress_bar(f"{sc.name} ({algo})"))  # type: ignore[arg-type]
    metrics = compute_metrics(res)
    write_outputs(res, metrics, out)
    if plots:
        from hil.plots import write_plots

        write_plots(res, out)
    return metrics


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if args.out == "out":
        from hil.scenario import resolve_scenario

        out = out / resolve_scenario(args.scenario).stem
    metrics = fly(args.scenario, out, algorithm=args.algorithm, fdm=args.fdm,
                  duration=args.duration, plots=not args.no_plots)
    print(summary_table(metrics))
    print(f"outputs in {out}/: metrics.json, trajectories.csv, can-*.log"
          + ("" if args.no_plots else ", ground_tracks.png, slot_error.png, modes.png"))
    return 0
