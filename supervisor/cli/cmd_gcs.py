"""``supervisor gcs keygen FILE``: the fleet's MAVLink 2 signing key for the ground link.

Writes 32 random bytes as 64 hex digits to a new file with mode 0600 (never overwriting an
existing key: every aircraft and ground station of the fleet holds the same one). Name it in
``[gcs] key_file``; give the same key to the ground station (docs/ground-station.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from supervisor.errors import ConfigError
from supervisor.gcs import keys

EXIT_OK = 0


def register(subparsers: Any) -> None:
    """Add the ``gcs`` command and its ``keygen`` subcommand."""
    parser = subparsers.add_parser("gcs", help="the MAVLink ground link",
                                   description="The MAVLink ground link ([gcs] in the config).")
    sub = parser.add_subparsers(title="subcommands", metavar="SUBCOMMAND", required=True)
    keygen = sub.add_parser("keygen", help="write a new signing key (mode 0600)",
                            description="Write a new MAVLink 2 signing key to FILE (64 hex "
                                        "digits, mode 0600); refuses to overwrite a file.")
    keygen.add_argument("file", type=Path, metavar="FILE")
    keygen.set_defaults(func=_keygen)


def _keygen(args: argparse.Namespace) -> int:
    try:
        keys.generate(args.file)
    except FileExistsError as exc:
        raise ConfigError("exists: not overwriting a signing key", str(args.file)) from exc
    except OSError as exc:
        raise ConfigError(f"cannot write signing key: {exc.strerror}", str(args.file)) from exc
    print(f"{args.file}: new signing key (mode 0600); name it in [gcs] key_file")
    return EXIT_OK
