"""Entry point of the ``supervisor`` command.

Each subcommand lives in its own module ``supervisor.cli.cmd_<name>`` that defines
``register(subparsers) -> None`` (adds its parser and sets ``func``) and is discovered here,
so adding a subcommand never touches this file. Errors the user can fix (bad config, bad
files) reach the terminal as one line and exit code 2; no traceback reaches a user for bad
input.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from types import ModuleType

from supervisor import __version__
from supervisor.errors import SupervisorError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _subcommand_modules(package: str, only: str | None = None) -> list[ModuleType]:
    pkg = importlib.import_module(package)
    names = sorted(
        m.name for m in pkgutil.iter_modules(pkg.__path__) if m.name.startswith("cmd_")
        and (only is None or m.name == f"cmd_{only}")
    )
    return [importlib.import_module(f"{package}.{name}") for name in names]


def build_parser(prog: str, description: str, package: str, version: str,
                 only: str | None = None) -> argparse.ArgumentParser:
    """A parser whose subcommands are the ``cmd_*`` modules of ``package`` (only
    ``cmd_ONLY`` when given: the service's start-up need not import the others)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"%(prog)s {version}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND", required=True)
    for module in _subcommand_modules(package, only):
        module.register(sub)
    return parser


def dispatch(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse ``argv``, run the chosen subcommand, and turn user errors into one line."""
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except SupervisorError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # a root-only file or device met outside the paths that say so themselves
        from supervisor.privilege import denied_cause

        if denied_cause(exc) is None:
            raise
        print(f"{parser.prog}: error: {permission_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130


def permission_line(exc: OSError) -> str:
    """One line for a permission error: what was tried, that it needs root or a group, and
    the command to run with sudo."""
    from supervisor.errors import os_error_text
    from supervisor.privilege import denied_cause

    denied = denied_cause(exc) or exc
    what = f"cannot access {denied.filename}" if denied.filename else "permission denied"
    return f"{what}: {os_error_text(denied)}"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``supervisor`` command."""
    args = list(sys.argv[1:] if argv is None else argv)
    running = args[:1] == ["run"]
    if running:
        # Building the parser imports every subcommand (shapely, numpy, ...: seconds on a
        # slow CPU). A stop asked for meanwhile (systemd, the real-time bench) is a clean
        # exit, as it is once 'run' installs its own handlers.
        import signal

        def _stop(signum: int, _frame: object) -> None:
            raise SystemExit(0)

        signal.signal(signal.SIGTERM, _stop)
    parser = build_parser(
        "supervisor",
        "On-board mission supervisor for UAV formation flight over CAN.",
        "supervisor.cli",
        __version__,
        only="run" if running else None,
    )
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
