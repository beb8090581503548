"""``supervisor rules``: check and test rule files, show the templates they can use.

* ``supervisor rules check [DIR...]``: load the files into a scratch engine and print every
  problem as ``FILE:LINE:COL: message`` (``FILE:LINE: message`` where the column is not
  known), naming the construct (CLIPS's own message for syntax errors and unknown slots);
  exit 2 when there is any. A file that defines nothing gets a ``note:`` line (not a
  problem). Without DIR: the rules the service runs (``--config``,
  else ``/etc/uav-supervisor/supervisor.toml``, else the shipped rules).
* ``supervisor rules test [DIR...]``: run the cases in ``DIR/tests/*.toml``, one line per case;
  exit 1 when a case fails or a rule is fired by no case; ``--coverage`` adds, per rule, how
  many times it fired and in how many cases, and lists the rules no case reaches.
* ``supervisor rules explain``: one tick explained (input facts, every claim and the rule
  that asserted it, why the winner won): a test case's step (``--case FILE --name NAME
  [--step N]``) or an instant of a replay (``--replay LOG --config FILE --at T``);
  ``--json`` for tools.
* ``supervisor rules templates``: print the fact templates (the host's contract).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from supervisor.errors import ConfigError, RuleError, os_error_text
from supervisor.rules.authoring import TestReport, check_rules, run_rule_test_report
from supervisor.rules.facts import HOST_TEMPLATES
from supervisor.rules.source import empty_file_notes

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

#: The installed service's config (deploy/systemd/uav-supervisor.service).
SERVICE_CONFIG = Path("/etc/uav-supervisor/supervisor.toml")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``rules`` subcommand and its own subcommands."""
    parser = subparsers.add_parser(
        "rules", help="check and test rule files (.clp)",
        description="Check and test the CLIPS rules that arbitrate between the modules. "
                    "Several directories load in the order given (e.g. the shipped rules, "
                    "then a site's own).")
    sub = parser.add_subparsers(title="rules commands", metavar="ACTION", required=True)

    check = sub.add_parser("check", help="report every problem in the rule files (exit 2)",
                           description="Load rule files into a scratch engine and report "
                                       "every syntax error, unknown template, slot or "
                                       "function, and unmarked redefinition as "
                                       "FILE:LINE:COL: message.")
    check.add_argument("dirs", nargs="*", type=Path, metavar="DIR",
                       help="rule directory (its *.clp files, in name order) or a .clp file "
                            "(default: the rules the service runs, see --config)")
    _add_config_arg(check, "check")
    check.add_argument("--allow-override", action="store_true",
                       help="accept redefinitions across files without '; override: NAME'")
    check.set_defaults(func=run_check)

    test = sub.add_parser("test", help="run the test cases beside the rules (exit 1)",
                          description="Run the cases in DIR/tests/*.toml on a fresh engine "
                                      "each and print one line per case.")
    test.add_argument("dirs", nargs="*", type=Path, metavar="DIR",
                      help="rule directory (default: the rules the service runs, see "
                           "--config)")
    _add_config_arg(test, "test")
    test.add_argument("--allow-override", action="store_true",
                      help="accept redefinitions across files without '; override: NAME'")
    test.add_argument("--cases", nargs="+", type=Path, metavar="TOML",
                      help="case files to run instead of DIR/tests/*.toml")
    test.add_argument("-q", "--quiet", action="store_true", help="print only failures")
    test.add_argument("--coverage", action="store_true",
                      help="per rule: times fired and cases that fire it; rules no case "
                           "reaches")
    test.set_defaults(func=run_test)

    explain = sub.add_parser(
        "explain", help="explain one decision: input facts, every claim, why the winner won",
        description="Explain one tick: the input facts, every claim asserted and by which "
                    "rule, and why the winner won (priority, then the tie-break of "
                    "select-decision). The tick is a test case's step (--case, --name, "
                    "--step) or an instant of a replay of a recorded log (--replay, --config, "
                    "--at).")
    explain.add_argument("dirs", nargs="*", type=Path, metavar="DIR",
                         help="rule directories (default: the case file's rules, or the "
                              "config's for a replay)")
    explain.add_argument("--case", type=Path, metavar="TOML", help="a test case file")
    explain.add_argument("--name", help="the case's name")
    explain.add_argument("--step", type=int, help="the step (1-based; default: the last)")
    explain.add_argument("--replay", type=Path, metavar="LOG", help="a recorded CAN log")
    explain.add_argument("--config", type=Path, help="the config the aircraft flew with")
    explain.add_argument("--at", type=float, metavar="T",
                         help="the replay instant (s, log time: the tick at or before it)")
    explain.add_argument("--json", action="store_true", help="JSON instead of text")
    explain.add_argument("--allow-override", action="store_true",
                         help="accept redefinitions across files without '; override: NAME'")
    explain.set_defaults(func=run_explain)

    templates = sub.add_parser("templates", help="print the fact templates rules can use")
    templates.set_defaults(func=run_templates)


def _add_config_arg(parser: argparse.ArgumentParser, verb: str) -> None:
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help=f"{verb} the rules this config runs with (default, when no DIR "
                             f"is given: {SERVICE_CONFIG} if it exists, else the shipped "
                             "rules)")


def _rules_arg(dirs: list[Path]) -> Path | list[Path]:
    return dirs[0] if len(dirs) == 1 else dirs


def service_rules(args: argparse.Namespace) -> Path | list[Path]:
    """The directories given, else the rules of ``--config``, else those of the installed
    service's config, else the shipped rules (said on stderr, so the user knows which).
    A config that cannot be read is a ``ConfigError`` naming it."""
    if args.dirs:
        return _rules_arg(args.dirs)
    from supervisor.app import SHIPPED_RULES, rules_dir
    from supervisor.config import load_config

    config = args.config
    if config is None and _service_config_exists():
        config = SERVICE_CONFIG
    if config is None:
        print(f"rules: {SHIPPED_RULES} (the shipped rules; no {SERVICE_CONFIG})",
              file=sys.stderr)
        return SHIPPED_RULES
    found = rules_dir(load_config(config))
    print(f"rules: {found} (the rules {config} runs with)", file=sys.stderr)
    return found


def _service_config_exists() -> bool:
    """Whether the installed service's config is there. Its directory is root's and the
    service group's only: a user outside both cannot even tell, and is told to use sudo
    (a ``ConfigError``) rather than silently given the shipped rules."""
    try:
        return SERVICE_CONFIG.exists()
    except PermissionError as exc:
        raise ConfigError(f"cannot tell which rules the service runs with: "
                          f"{os_error_text(exc)}", str(SERVICE_CONFIG)) from exc


def run_check(args: argparse.Namespace) -> int:
    """Print every problem; exit 2 if any."""
    rules = service_rules(args)
    problems = check_rules(rules, allow_override=args.allow_override)
    for note in empty_file_notes(rules):
        print(note, file=sys.stderr)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"{len(problems)} problem(s)", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("rules OK")
    return EXIT_OK


def run_test(args: argparse.Namespace) -> int:
    """Print one line per case; exit 1 on any failure (2 if the rules do not check)."""
    report = run_rule_test_report(service_rules(args), allow_override=args.allow_override,
                                  cases=args.cases)
    for r in report.results:
        if not (args.quiet and r.passed):
            print(r)
    if args.coverage:
        print(coverage_table(report))
    for name in report.unfired_rules:
        print(f"FAIL rule '{name}' is fired by no test case")
    passed = sum(r.passed for r in report.results)
    print(f"{passed}/{len(report.results)} cases passed"
          + (f", {len(report.unfired_rules)} rule(s) without a case"
             if report.unfired_rules else ""))
    return EXIT_OK if report.ok else EXIT_FAILED


def coverage_table(report: TestReport) -> str:
    """Per rule: times fired, cases that fire it; then the share reached."""
    width = max((len(r) for r in report.rules), default=4)
    lines = [f"{'rule':<{width}}  fires  cases"]
    for name in report.rules:
        lines.append(f"{name:<{width}}  {report.fire_counts[name]:>5}  "
                     f"{report.case_counts[name]:>5}"
                     + ("  <- no case reaches it" if not report.fire_counts[name] else ""))
    reached = sum(1 for r in report.rules if report.fire_counts[r])
    lines.append(f"coverage: {reached}/{len(report.rules)} rules "
                 f"({100.0 * report.coverage:.0f} %) fired by the cases")
    return "\n".join(lines)


def run_explain(args: argparse.Namespace) -> int:
    """Print the explanation of one tick (exit 2 for bad arguments or input)."""
    from supervisor.rules.explain import explain, explain_case

    if (args.case is None) == (args.replay is None):
        raise RuleError("explain: give either --case FILE --name NAME, or --replay LOG "
                        "--config FILE --at T")
    if args.case is not None:
        if args.name is None:
            raise RuleError("explain: --case needs --name (the case's name)")
        rules = _rules_arg(args.dirs) if args.dirs else args.case.resolve().parent.parent
        result = explain_case(rules, args.case, args.name, args.step,
                              allow_override=args.allow_override)
    else:
        if args.config is None or args.at is None:
            raise RuleError("explain: --replay needs --config FILE and --at T")
        from supervisor.replay.runner import tick_index_at
        from supervisor.replay.session import run_session

        s = run_session(args.replay, args.config, args.dirs or None, capture_at=args.at,
                        stop_after_capture=True)
        snapshot = s.candidate.snapshot
        tick = s.plan.ticks[tick_index_at(s.plan, args.at)]
        if snapshot is None:
            raise RuleError(f"{args.replay}: no tick at {args.at:g} s")
        result = explain(snapshot, f"{args.replay}: tick at {tick.t:.3f} s of the replay")
    print(result.to_json() if args.json else result.text())
    return EXIT_OK


def run_templates(args: argparse.Namespace) -> int:
    """Print the templates."""
    print(HOST_TEMPLATES.strip())
    return EXIT_OK
