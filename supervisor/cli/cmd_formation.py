"""``supervisor formation``: check, show and generate formation specification files.

``check`` validates files and prints one line per problem (exit 2 if any file is bad);
``show`` prints the slot table with every slot resolved to an offset from the leader;
``template`` writes one of the seven thesis formations for N aircraft at a given spacing.
The file format is described in docs/formation-format.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from supervisor.errors import FormationError
from supervisor.formation.margins import Conditions, check_margins
from supervisor.formation.spec import UNITS, FormationSpec, FormationSpecError, load_formation
from supervisor.formation.templates import (
    DEFAULT_EMERGENCY_SPACE,
    DEFAULT_PERSONAL_SPACE,
    KINDS,
    make_formation,
)

EXIT_OK = 0
EXIT_BAD_INPUT = 2

_FORMAT_HELP = (
    "File format: the thesis's formation.json (Listing A.1) extended with explicit slot "
    "offsets, accepted distance ranges, units, aircraft ids and a succession order; see "
    "docs/formation-format.md."
)


def register(subparsers: Any) -> None:
    """Add the ``formation`` command and its subcommands."""
    parser = subparsers.add_parser(
        "formation",
        help="check, show or generate formation specification files",
        description="Check, show or generate formation specification files. " + _FORMAT_HELP,
    )
    sub = parser.add_subparsers(title="subcommands", metavar="SUBCOMMAND", required=True)

    check = sub.add_parser(
        "check",
        help="validate formation files",
        description="Validate formation files. Prints 'FILE: ok (NAME, N drones)' for a good "
                    "file, or one 'FILE:LINE:COL: why' / 'FILE: json.path: why' line per "
                    "problem. Exit status 0 if all files are valid, 2 otherwise.",
    )
    check.add_argument("files", nargs="+", metavar="FILE", help="formation JSON file(s)")
    cond = check.add_argument_group(
        "flight conditions", "The spacing is checked against the expected slot error and the "
        "collision-avoidance age margin in these conditions (supervisor/formation/margins.py): "
        "a pair that may come inside emergency space is refused (exit 2), one that may come "
        "inside personal space is warned of.")
    cond.add_argument("--latency", type=float, default=0.5, metavar="S",
                      help="radio link latency, s (default: 0.5)")
    cond.add_argument("--jitter", type=float, default=0.0, metavar="S",
                      help="radio link jitter, s (default: 0)")
    cond.add_argument("--rate", type=float, default=5.0, metavar="HZ",
                      help="own-state broadcast rate, Hz (default: 5)")
    cond.add_argument("--wind", type=float, default=0.0, metavar="M/S",
                      help="wind speed, m/s (default: 0)")
    cond.add_argument("--gps-sigma", type=float, default=0.0, metavar="M",
                      help="GPS position noise, sigma in m (default: 0)")
    check.set_defaults(func=run_check)

    show = sub.add_parser(
        "show",
        help="print the slot table of a formation file",
        description="Print a table of the formation's drones and slots: aircraft id, role, "
                    "leader, what the slot is relative to, its offset from the LEADER (along "
                    "+ ahead, cross + right, up + above, chains resolved), horizontal distance "
                    "to the leader, accepted distance range and personal/emergency spaces.",
    )
    show.add_argument("file", metavar="FILE", help="formation JSON file")
    show.add_argument("--units", choices=sorted(UNITS), default="m",
                      help="units to display lengths in (default: m)")
    show.set_defaults(func=run_show)

    tpl = sub.add_parser(
        "template",
        help="write a formation from one of the seven templates",
        description="Write a formation of KIND for COUNT aircraft SPACING metres apart, in the "
                    "extended format (metres, explicit offsets, chains). Kinds: "
                    + ", ".join(KINDS) + ". Box needs an even count >= 4, finger >= 3.",
    )
    tpl.add_argument("kind", metavar="KIND", choices=KINDS, help="one of: " + ", ".join(KINDS))
    tpl.add_argument("--count", "-n", type=int, required=True, metavar="N",
                     help="number of aircraft including the leader (>= 2)")
    tpl.add_argument("--spacing", "-s", type=float, required=True, metavar="S",
                     help="distance between neighbouring aircraft in metres (horizontal)")
    tpl.add_argument("--altitude-step", type=float, default=0.0, metavar="M",
                     help="each slot this many metres above (negative: below) the aircraft it "
                          "keys on (default: 0)")
    tpl.add_argument("--personal-space", type=float, default=DEFAULT_PERSONAL_SPACE,
                     metavar="M", help=f"personal space radius, m (default: "
                                       f"{DEFAULT_PERSONAL_SPACE:g})")
    tpl.add_argument("--emergency-space", type=float, default=DEFAULT_EMERGENCY_SPACE,
                     metavar="M", help=f"emergency space radius, m (default: "
                                       f"{DEFAULT_EMERGENCY_SPACE:g})")
    tpl.add_argument("--name", help="formation name (default: KIND_COUNT)")
    tpl.add_argument("--output", "-o", metavar="FILE",
                     help="write to FILE instead of standard output")
    tpl.set_defaults(func=run_template)


def _problems(exc: FormationError) -> list[str]:
    return exc.problems if isinstance(exc, FormationSpecError) else [str(exc)]


def run_check(args: argparse.Namespace) -> int:
    """Validate each file and its margins in the given conditions; one line per good file,
    per problem and per warning."""
    try:
        conditions = Conditions(args.latency, args.jitter, args.rate, args.wind,
                                args.gps_sigma)
    except ValueError as exc:
        print(f"formation check: bad flight conditions: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    status = EXIT_OK
    for path in args.files:
        try:
            spec = load_formation(path)
        except FormationError as exc:
            for line in _problems(exc):
                print(line)
            status = EXIT_BAD_INPUT
            continue
        report = check_margins(spec, conditions)
        for line in report.lines():
            print(f"{path}: {line}")
        if report.refused:
            status = EXIT_BAD_INPUT
            print(f"{path}: refused ({spec.name}: {len(report.refused)} pair(s) may come inside "
                  f"emergency space; expected slot error {report.slot_error:.1f} m)")
            continue
        print(f"{path}: ok ({spec.name}, {len(spec.drones)} drones"
              + (f", {len(report.warned)} warning(s)" if report.warned else "") + ")")
    return status


def format_table(spec: FormationSpec, units: str = "m") -> str:
    """The slot table ``supervisor formation show`` prints (lengths in ``units``)."""
    k = 1.0 / UNITS[units]
    header = ["drone", "id", "role", "leader", "relative_to", f"along_{units}",
              f"cross_{units}", f"up_{units}", f"distance_{units}", f"range_{units}",
              f"personal_{units}", f"emergency_{units}"]
    rows = [header]
    for d in spec.drones:
        row = [d.name, str(d.aircraft_id), d.role or "-", "yes" if d.is_leader else "no"]
        if d.name in spec.slots:
            g = spec.slot_geometry(d.name)
            row += [spec.slots[d.name].relative_to, f"{g.along * k:.1f}", f"{g.cross * k:.1f}",
                    f"{g.up * k:.1f}", f"{g.horizontal_distance * k:.1f}",
                    f"{g.distance_min * k:.1f}..{g.distance_max * k:.1f}"]
        else:
            row += ["-", "0.0", "0.0", "0.0", "0.0", "-"]
        row += [f"{d.personal_space * k:g}", f"{d.emergency_space * k:g}"]
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = [
        f"{spec.name}: {len(spec.drones)} drones, leader "
        f"{spec.leader_name}{'' if spec.has_leader else ' (virtual)'}, succession "
        + " > ".join(spec.succession),
    ]
    numeric = {1, 5, 6, 7, 8, 9, 10, 11}
    for r in rows:
        lines.append("  ".join(c.rjust(w) if i in numeric else c.ljust(w)
                               for i, (c, w) in enumerate(zip(r, widths, strict=True))).rstrip())
    return "\n".join(lines)


def run_show(args: argparse.Namespace) -> int:
    """Print the slot table of one file."""
    try:
        spec = load_formation(args.file)
    except FormationError as exc:
        for line in _problems(exc):
            print(line, file=sys.stderr)
        return EXIT_BAD_INPUT
    print(format_table(spec, args.units))
    return EXIT_OK


def run_template(args: argparse.Namespace) -> int:
    """Generate a template formation and write it."""
    try:
        spec = make_formation(args.kind, args.count, args.spacing,
                              altitude_step=args.altitude_step,
                              personal_space=args.personal_space,
                              emergency_space=args.emergency_space, name=args.name)
    except FormationError as exc:
        for line in _problems(exc):
            print(line, file=sys.stderr)
        return EXIT_BAD_INPUT
    text = spec.to_json()
    if args.output:
        try:
            Path(args.output).write_text(text, encoding="utf-8")
        except OSError as exc:
            raise FormationError(f"cannot write: {exc.strerror or exc}", args.output) from exc
        print(f"{args.output}: wrote {spec.name} ({len(spec.drones)} drones)")
    else:
        sys.stdout.write(text)
    return EXIT_OK
