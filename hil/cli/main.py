"""Entry point of the ``hil-bench`` command (subcommands: ``hil.cli.cmd_<name>``)."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from supervisor import __version__
from supervisor.cli.main import build_parser, dispatch


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``hil-bench`` command."""
    parser = build_parser(
        "hil-bench",
        "Hardware-in-the-loop bench: fly formation scenarios with JSBSim aircraft on CAN.",
        "hil.cli",
        __version__,
    )
    return dispatch(parser, argv)


if __name__ == "__main__":
    sys.exit(main())
