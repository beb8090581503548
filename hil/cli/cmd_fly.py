"""``hil-bench fly``: fly one scenario and write its outputs.

Two modes: ``inprocess`` (the default: every supervisor in the bench process, lock-step on
virtual buses, deterministic, faster than real time) and ``realtime`` (each supervisor a
``supervisor run`` process on its own SocketCAN bus, the bench paced by the wall clock; see
``hil.realtime``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hil.metrics import compute_metrics, summary_table, write_outputs
from supervisor.errors import ConfigError

if TYPE_CHECKING:
    from hil.scenario import Scenario

MODES = ("inprocess", "realtime")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fly", help="fly a scenario on the bench and write metrics, logs and plots",
        description="Fly SCENARIO (a TOML file, or the name of a shipped one such as v3) with "
                    "JSBSim aircraft, each on its own CAN bus with its autopilot node, "
                    "its supervisor and the radio link. Mode inprocess (default): everything "
                    "in this process on python-can virtual buses, lock-step and deterministic. "
                    "Mode realtime: each supervisor is a real 'supervisor run --config FILE' "
                    "process on its own SocketCAN bus (vcan0, vcan1, ... or --channel-prefix), "
                    "the bench paced by the wall clock; needs the interfaces (sudo ip link add "
                    "dev vcan0 type vcan; sudo ip link set up vcan0; one per aircraft) or "
                    "tools/uml/run-in-uml.sh. Writes metrics.json, trajectories.csv, one "
                    "candump log per bus, each supervisor's config (for 'supervisor "
                    "replay') and PNG plots into --out (realtime also the supervisors' "
                    "logs), and prints a summary table.")
    p.add_argument("scenario", help="scenario file or shipped scenario name")
    p.add_argument("--out", "-o", default="out",
                   help="output directory (default: out/NAME, realtime out/NAME-realtime)")
    p.add_argument("--algorithm", choices=("predictive", "thesis"),
                   help="override the scenario's formation algorithm")
    p.add_argument("--fdm", choices=("jsbsim", "pointmass"), help="override the flight model")
    p.add_argument("--duration", type=float, help="override the duration (s)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--mode", choices=MODES, default="inprocess",
                   help="inprocess (lock-step, default) or realtime (supervisor processes on "
                        "SocketCAN)")
    p.add_argument("--channel-prefix", default="vcan", metavar="PREFIX",
                   help="realtime: the buses are PREFIX0, PREFIX1, ... (default: vcan)")
    p.add_argument("--channel-offset", type=int, default=0, metavar="N",
                   help="realtime: number of the first aircraft's bus (default: 0)")
    p.add_argument("--intent", choices=("on", "off", "lie"),
                   help="override what the leader announces of its turns ([leader] intent: "
                        "on, off, or lie: each turn announced the other way round)")
    p.add_argument("--gcs", metavar="URL",
                   help="stream every aircraft to a MAVLink ground station and take its "
                        "commands (udpout:127.0.0.1:14550 for QGroundControl; system id = "
                        "aircraft id + 1); inprocess: paced to real time; realtime: each "
                        "supervisor process gets its own link from a [gcs] section in its "
                        "config (docs/ground-station.md)")
    p.add_argument("--gcs-key", metavar="FILE",
                   help="with --gcs: the fleet's signing key (supervisor gcs keygen FILE, "
                        "mode 0600); commands, parameter sets and uploads are accepted only "
                        "signed with it (default: unsigned, with a warning)")
    p.add_argument("--state-dir", metavar="DIR",
                   help="inprocess: each supervisor's state directory is DIR/aircraftN: "
                        "what the ground uploads is kept there and flown again by the next "
                        "run, as after a restart (default: none, uploads are not kept)")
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
        duration: float | None = None, plots: bool = True, quiet: bool = False,
        mode: str = "inprocess", channel_prefix: str = "vcan", channel_offset: int = 0,
        gcs: str | None = None, intent: str | None = None,
        state_dir: Path | None = None, gcs_key: Path | None = None) -> dict[str, Any]:
    """Fly and write everything; returns the metrics (``realtime`` mode adds a ``realtime``
    section: late and skipped steps, supervisor process health)."""
    from hil.scenario import load_scenario

    sc = load_scenario(scenario)
    changes: dict[str, object] = {}
    if fdm:
        changes["fdm"] = fdm
    if duration:
        changes["duration_s"] = duration
    if intent:
        changes["leader_intent"] = intent
    if changes:
        sc = sc.with_(**changes)
    return fly_scenario(sc, out, algorithm=algorithm, plots=plots, quiet=quiet, mode=mode,
                        channel_prefix=channel_prefix, channel_offset=channel_offset, gcs=gcs,
                        state_dir=state_dir, gcs_key=gcs_key)


def fly_scenario(sc: Scenario, out: Path, *, algorithm: str | None = None,
                 plots: bool = True, quiet: bool = False, mode: str = "inprocess",
                 channel_prefix: str = "vcan", channel_offset: int = 0,
                 gcs: str | None = None, state_dir: Path | None = None,
                 gcs_key: Path | None = None) -> dict[str, Any]:
    """:func:`fly` for a scenario already loaded (and perhaps changed: ``hil.sweep``)."""
    from hil.bench import Bench, BenchResult

    if mode not in MODES:
        raise ValueError(f"mode {mode!r} is not one of {', '.join(MODES)}")
    if state_dir is not None and mode != "inprocess":
        raise ConfigError("the bench's state directory is in-process only for now",
                          "--state-dir")
    algo = algorithm or sc.algorithm
    show = None if quiet else progress_bar(f"{sc.name} ({algo}, {mode})")
    res: BenchResult
    if mode == "realtime":
        from hil.realtime import RealtimeBench, realtime_metrics

        with RealtimeBench(sc, out, algorithm=algo, channel_prefix=channel_prefix,
                           channel_offset=channel_offset, gcs=gcs, gcs_key=gcs_key) as rt:
            res = rt.run(show)  # type: ignore[arg-type]
        metrics = realtime_metrics(res)
    else:
        with Bench(sc, algorithm=algo, log_dir=out, gcs=gcs, state_dir=state_dir,
                   gcs_key=gcs_key) as bench:
            res = bench.run(show)  # type: ignore[arg-type]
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

        out = out / (resolve_scenario(args.scenario).stem
                     + ("-realtime" if args.mode == "realtime" else ""))
    metrics = fly(args.scenario, out, algorithm=args.algorithm, fdm=args.fdm,
                  duration=args.duration, plots=not args.no_plots, mode=args.mode,
                  channel_prefix=args.channel_prefix, channel_offset=args.channel_offset,
                  gcs=args.gcs, intent=args.intent,
                  state_dir=Path(args.state_dir) if args.state_dir else None,
                  gcs_key=Path(args.gcs_key) if args.gcs_key else None)
    print(summary_table(metrics))
    if "realtime" in metrics:
        print(realtime_summary(metrics["realtime"]))
    print(f"outputs in {out}/: metrics.json, trajectories.csv, can-*.log, supervisor-*.toml, "
          "formation.json"
          + ("" if args.no_plots else ", ground_tracks.png, slot_error.png, modes.png")
          + (", supervisor-*.log" if args.mode == "realtime" else ""))
    return 0


def realtime_summary(rt: dict[str, Any]) -> str:
    """Two lines on how a real-time run kept time and how its supervisor processes fared."""
    n = len(rt["channels"])
    beating = sum(1 for v in rt["status_frames"].values() if v > 0)
    return (f"real time: {rt['steps']} steps, {rt['overruns']} overran "
            f"({rt['skipped_steps']} skipped), longest step {1e3 * rt['max_step_s']:.0f} ms; "
            f"start-up {rt['startup_s']:.1f} s\n"
            f"supervisor processes: {beating}/{n} sent heartbeats, {rt['crashes']} crashed, "
            f"{rt['kills']} killed, {rt['restarts']} restarted; buses "
            + ", ".join(f"{k}={v}" for k, v in rt["channels"].items()))
