"""``supervisor check``: validate a config and everything it names, without flying."""

from __future__ import annotations

import argparse
import os

from supervisor.errors import SupervisorError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check", help="validate the config, DBC, formation, mission and rules",
        description="Validate a supervisor config and every file it names (DBC, formation, "
                    "mission, rules). Prints one line per problem and exits 2 if any; prints "
                    "a summary and exits 0 if all is well. Nothing is sent on the bus.")
    p.add_argument("--config", "-c", required=True, help="path to supervisor.toml")
    p.set_defaults(func=run)


def check_all(config_path: str) -> list[str]:
    """Every problem found, one line each (empty when all is well). The state directory
    defaults to systemd's ``$STATE_DIRECTORY`` (set for ExecStartPre= and ExecStart=)."""
    from supervisor.config import ConfigProblems, load_config

    try:
        cfg = load_config(config_path, state_directory=os.environ.get("STATE_DIRECTORY"))
    except ConfigProblems as exc:
        return exc.problems
    except SupervisorError as exc:
        return [str(exc)]
    problems: list[str] = []
    from supervisor.io.codes import status_codes
    from supervisor.io.contract import Contract

    try:
        status_codes(Contract.load(cfg.dbc))  # the frames and the heartbeat's code tables
    except SupervisorError as exc:
        problems.append(str(exc))
    from supervisor.assembly import assemble

    try:
        assemble(cfg)  # the same checks Supervisor.__init__ runs
    except ConfigProblems as exc:
        problems.extend(exc.problems)
    from supervisor.app import rules_dir
    from supervisor.rules.authoring import check_rules

    for prob in check_rules(rules_dir(cfg)):
        problems.append(str(prob))
    return problems


def run(args: argparse.Namespace) -> int:
    from supervisor.logs import print_problem

    problems = check_all(args.config)
    for line in problems:
        print_problem(line)
    if problems:
        return 2
    print(f"{args.config}: ok")
    return 0
