"""``supervisor replay LOG --config supervisor.toml [--rules DIR...] --out DIR``.

Runs the supervisor lock-step over a recorded CAN log (candump ``-L``, ASC, BLF: python-can's
readers), on the log's clock, with no bus and no wall clock, and writes the decision timeline
and, where the log holds the aircraft's own ``SUP_Command``/``SUP_Status`` frames, the diff
against them (see ``supervisor.replay``). ``--rules`` replays changed rules; the rules that
flew (the config's) run beside them to name the rule behind each recorded decision.

Bad input (a config, log or rules that do not load or check, a log without the aircraft's
telemetry) is one line naming the file (and line), exit 2, and nothing written.
"""

from __future__ import annotations

import argparse
from pathlib import Path

EXIT_OK = 0
EXIT_DIFF = 1


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``replay`` subcommand."""
    p = sub.add_parser(
        "replay", help="replay a recorded CAN log through the supervisor (and changed rules)",
        description="Run the supervisor lock-step over LOG (candump -L .log, .asc, .blf) with "
                    "time from the log; write timeline.csv (every tick's mode, module, rule, "
                    "reason and commanded targets) and diff.csv (every interval where the "
                    "replayed decision differs from the aircraft's recorded SUP_Command / "
                    "SUP_Status, both rules named) into --out. The bench writes each "
                    "aircraft's config next to its log (supervisor-NAME.toml).")
    p.add_argument("log", type=Path, metavar="LOG", help="the recorded CAN log of one aircraft")
    p.add_argument("--config", "-c", type=Path, required=True,
                   help="the supervisor.toml the aircraft flew with")
    p.add_argument("--rules", nargs="+", type=Path, metavar="DIR",
                   help="rules to replay instead of the config's (directories load in order)")
    p.add_argument("--out", "-o", type=Path, required=True, help="output directory")
    p.add_argument("--coverage", action="store_true",
                   help="count rule firings: coverage.csv, and the rules never reached")
    p.add_argument("--check", action="store_true",
                   help="exit 1 when the replayed decisions differ from the recorded ones")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Replay, write the files, print a summary."""
    from supervisor.replay import output
    from supervisor.replay.session import run_session
    from supervisor.rules.engine import freeze_startup_objects

    freeze_startup_objects()  # a replay is one long run, as the service is
    s = run_session(args.log, args.config, args.rules, coverage=args.coverage)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    written = [output.TIMELINE_FILE]
    output.write_timeline(out / output.TIMELINE_FILE, s.candidate.ticks)
    if s.plan.has_record:
        output.write_diff(out / output.DIFF_FILE, s.intervals)
        written.append(output.DIFF_FILE)
    if args.coverage:
        output.write_coverage(out / output.COVERAGE_FILE, s.candidate.rule_names,
                              s.candidate.fire_counts)
        written.append(output.COVERAGE_FILE)
    ticks = s.plan.ticks
    span = ticks[-1].t - ticks[0].t if ticks else 0.0
    print(f"replayed {len(ticks)} ticks ({span:.1f} s of log) of aircraft {s.config.name} "
          f"(id {s.config.aircraft_id}) in {s.wall_s:.2f} s"
          + (", rules " + " ".join(str(r) for r in args.rules) if args.rules else ""))
    if not s.plan.has_record:
        print("the log holds no SUP_Command of this aircraft: nothing to compare against")
    elif not s.intervals:
        print("decisions identical to the recorded ones: 0 diff intervals")
    else:
        seconds = sum(d.end - d.start for d in s.intervals)
        print(f"{len(s.intervals)} diff interval(s), {sum(d.ticks for d in s.intervals)} "
              f"ticks ({seconds:.1f} s):")
        for d in s.intervals[:10]:
            print(f"  {d.start:.1f}-{d.end:.1f} s: recorded {d.recorded_rule} "
                  f"({d.recorded_mode}/{d.recorded_module}), replayed {d.replayed_rule} "
                  f"({d.replayed_mode}/{d.replayed_module}); {', '.join(d.fields)}")
        if len(s.intervals) > 10:
            print(f"  ... and {len(s.intervals) - 10} more in {out / output.DIFF_FILE}")
    if args.coverage:
        counts = s.candidate.fire_counts
        unreached = [r for r in s.candidate.rule_names if not counts[r]]
        reached = len(s.candidate.rule_names) - len(unreached)
        print(f"coverage: {reached}/{len(s.candidate.rule_names)} rules fired"
              + (f"; never reached: {', '.join(unreached)}" if unreached else ""))
    print(f"wrote {', '.join(written)} in {out}/")
    return EXIT_DIFF if args.check and s.intervals else EXIT_OK
