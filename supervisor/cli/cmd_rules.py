"""``supervisor rules``: check and test rule files, show the templates they can use.

* ``supervisor rules check DIR...``: load the files into a scratch engine and print every
  problem as ``FILE:LINE: message`` (CLIPS's own message for syntax errors and unknown
  slots); exit 2 when there is any.
* ``supervisor rules test DIR...``: run the cases in ``DIR/tests/*.toml``, one line per case;
  exit 1 when a case fails or a rule is fired by no case.
* ``supervisor rules templates``: print the fact templates (the host's contract).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from supervisor.rules.authoring import check_rules, run_rule_test_report
from supervisor.rules.facts import HOST_TEMPLATES

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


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
                                       "every syntax error, unknown template or slot, and "
                                       "unmarked redefinition as FILE:LINE: message.")
    check.add_argument("dirs", nargs="+", type=Path, metavar="DIR",
                       help="rule directory (its *.clp files, in name order) or a .clp file")
    check.add_argument("--allow-override", action="store_true",
                       help="accept redefinitions across files without '; override: NAME'")
    check.set_defaults(func=run_check)

    test = sub.add_parser("test", help="run the test cases beside the rules (exit 1)",
                          description="Run the cases in DIR/tests/*.toml on a fresh engine "
                                      "each and print one line per case.")
    test.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="rule directory")
    test.add_argument("--allow-override", action="store_true",
                      help="accept redefinitions across files without '; override: NAME'")
    test.add_argument("--cases", nargs="+", type=Path, metavar="TOML",
                      help="case files to run instead of DIR/tests/*.toml")
    test.add_argument("-q", "--quiet", action="store_true", help="print only failures")
    test.set_defaults(func=run_test)

    templates = sub.add_parser("templates", help="print the fact templates rules can use")
    templates.set_defaults(func=run_templates)


def _rules_arg(dirs: list[Path]) -> Path | list[Path]:
    return dirs[0] if len(dirs) == 1 else dirs


def run_check(args: argparse.Namespace) -> int:
    """Print every problem; exit 2 if any."""
    problems = check_rules(_rules_arg(args.dirs), allow_override=args.allow_override)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"{len(problems)} problem(s)", file=sys.stderr)
        return EXIT_BAD_INPUT
    print("rules OK")
    return EXIT_OK


def run_test(args: argparse.Namespace) -> int:
    """Print one line per case; exit 1 on any failure (2 if the rules do not check)."""
    report = run_rule_test_report(_rules_arg(args.dirs), allow_override=args.allow_override,
                                  cases=args.cases)
    for r in report.results:
        if not (args.quiet and r.passed):
            print(r)
    for name in report.unfired_rules:
        print(f"FAIL rule '{name}' is fired by no test case")
    passed = sum(r.passed for r in report.results)
    print(f"{passed}/{len(report.results)} cases passed"
          + (f", {len(report.unfired_rules)} rule(s) without a case"
             if report.unfired_rules else ""))
    return EXIT_OK if report.ok else EXIT_FAILED


def run_templates(args: argparse.Namespace) -> int:
    """Print the templates."""
    print(HOST_TEMPLATES.strip())
    return EXIT_OK
