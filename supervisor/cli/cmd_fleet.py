"""``supervisor fleet``: plan a fleet's configuration bundles, check a fleet directory.

``plan FLEET.toml --out DIR`` writes ``DIR/aircraft-<name>/`` (``supervisor.toml``,
``formation.json``, ``mission.toml``, ``rules/``) for every aircraft, ``DIR/fleet.json``
(the formation's and mission's hashes) and ``DIR/summary.txt``; any problem is one line
naming the file, exit 2, and nothing is written (an existing non-empty ``DIR`` is refused).
``check DIR`` prints one line per inconsistency (exit 2) or ``DIR: ok``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from supervisor.errors import ConfigError
from supervisor.fleet.check import check_fleet
from supervisor.fleet.plan import FleetError, plan_fleet

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def register(subparsers: Any) -> None:
    """Add the ``fleet`` subcommand."""
    parser = subparsers.add_parser("fleet", help="plan or check a fleet's configuration",
                                   description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(title="actions", metavar="ACTION", required=True)
    plan = sub.add_parser("plan", help="write one bundle per aircraft from a fleet file")
    plan.add_argument("fleet", metavar="FLEET", help="fleet TOML file")
    plan.add_argument("--out", required=True, metavar="DIR", help="directory to write")
    plan.set_defaults(func=run_plan)
    check = sub.add_parser("check", help="check a fleet directory is consistent")
    check.add_argument("dir", metavar="DIR", help="a directory fleet plan wrote")
    check.set_defaults(func=run_check)


def run_plan(args: argparse.Namespace) -> int:
    """Plan, then write every file (nothing on any problem)."""
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        raise FleetError("exists and is not empty (nothing written)", str(out))
    try:
        files, summary = plan_fleet(args.fleet)
    except FleetError:
        raise
    except ConfigError as exc:
        raise FleetError(str(exc)) from exc
    for rel, text in files.items():
        p = out / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    for line in summary:
        print(line)
    print(f"wrote {out} ({sum(1 for r in files if r.endswith('supervisor.toml'))} bundles)")
    return EXIT_OK


def run_check(args: argparse.Namespace) -> int:
    """One line per problem; 2 if any."""
    problems = check_fleet(args.dir)
    for line in problems:
        print(line)
    if not problems:
        print(f"{args.dir}: ok")
    return EXIT_BAD_INPUT if problems else EXIT_OK
