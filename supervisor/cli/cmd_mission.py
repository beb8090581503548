"""``supervisor mission``: check and show mission files (TOML or QGroundControl ``.plan``).

``check FILE...`` loads each file strictly and runs the flyability checks (geofence, speeds,
climb gradients, waypoint spacing); it prints ``FILE: ok (...)`` or one line per problem and
exits 2 if any file has a problem. ``show FILE`` prints the waypoint table with leg lengths,
courses and cumulative distance, the fence, and the same problems (``--png`` draws them).
``survey``, ``square``, ``orbit`` and ``racetrack`` write a mission from a pattern for a
formation (:mod:`supervisor.cli.mission_patterns`).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path
from typing import Any

from supervisor.cli import mission_patterns
from supervisor.model import AircraftLimits
from supervisor.navigation.checks import mission_problems
from supervisor.navigation.mission import Mission, MissionFileError, load_mission

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def register(subparsers: Any) -> None:
    """Add the ``mission`` subcommand."""
    parser = subparsers.add_parser(
        "mission", help="check or show mission files (TOML or QGroundControl .plan)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(title="actions", metavar="ACTION", required=True)
    check = sub.add_parser("check", help="validate mission files; exit 2 on any problem",
                           description="Load each mission strictly and run the flyability "
                                       "checks. One line per problem; exit status 2 if any.")
    check.add_argument("files", nargs="+", metavar="FILE", help="mission .toml or .plan files")
    _limit_args(check)
    check.set_defaults(func=run_check)
    show = sub.add_parser("show", help="print a mission's waypoint table and checks",
                          description="Print the waypoints with leg lengths and courses, the "
                                      "geofence and any problems (exit 2 if any).")
    show.add_argument("file", metavar="FILE", help="mission .toml or .plan file")
    show.add_argument("--png", metavar="PNG", help="also draw the route, fence, area and "
                                                   "footprints to this PNG file")
    show.add_argument("--area", metavar="AREA", help="area TOML file to draw (with --png)")
    show.add_argument("--swath", type=float, metavar="M",
                      help="draw the footprints of a swath this wide along every leg")
    _limit_args(show)
    show.set_defaults(func=run_show)
    mission_patterns.register(sub, _limit_args)


def _limit_args(p: argparse.ArgumentParser) -> None:
    d = AircraftLimits()
    p.add_argument("--min-speed", type=float, default=d.min_speed,
                   help=f"airframe minimum speed, m/s (default {d.min_speed:g})")
    p.add_argument("--max-speed", type=float, default=d.max_speed,
                   help=f"airframe maximum speed, m/s (default {d.max_speed:g})")
    p.add_argument("--max-climb-rate", type=float, default=d.max_climb_rate,
                   help=f"airframe climb rate, m/s (default {d.max_climb_rate:g})")
    p.add_argument("--max-sink-rate", type=float, default=d.max_sink_rate,
                   help=f"airframe sink rate, m/s (default {d.max_sink_rate:g})")


def _limits(args: argparse.Namespace) -> AircraftLimits:
    d = AircraftLimits()
    return AircraftLimits(min_speed=args.min_speed, cruise_speed=d.cruise_speed,
                          max_speed=args.max_speed, max_bank=d.max_bank,
                          max_climb_rate=args.max_climb_rate, max_sink_rate=args.max_sink_rate)


def _route_length(mission: Mission) -> float:
    pts = mission.local_points()
    total = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(pts))
    if mission.loop and len(pts) > 1:
        total += math.hypot(pts[0][0] - pts[-1][0], pts[0][1] - pts[-1][1])
    return total


def run_check(args: argparse.Namespace) -> int:
    """Check every file; print problems one per line; 2 if any file has one."""
    limits = _limits(args)
    bad = False
    for f in args.files:
        try:
            mission = load_mission(f)
        except MissionFileError as exc:
            for line in exc.problems:
                print(line)
            bad = True
            continue
        problems = mission_problems(mission, limits)
        for line in problems:
            print(line)
        if problems:
            bad = True
        else:
            print(f"{f}: ok ({len(mission.waypoints)} waypoints, "
                  f"{_route_length(mission) / 1000:.2f} km{', loop' if mission.loop else ''}, "
                  f"end {mission.end}{', geofence' if mission.geofence else ''})")
    return EXIT_BAD_INPUT if bad else EXIT_OK


def run_show(args: argparse.Namespace) -> int:
    """Print the mission's table, fence and problems; 2 if it has problems."""
    try:
        mission = load_mission(args.file)
    except MissionFileError as exc:
        for line in exc.problems:
            print(line)
        return EXIT_BAD_INPUT
    limits = _limits(args)
    out = sys.stdout
    h = mission.home
    print(f"mission {mission.name or args.file!s}: home {h.lat_deg:.6f}, {h.lon_deg:.6f}, "
          f"{h.alt_m:.1f} m AMSL", file=out)
    print(f"{'#':>3} {'name':<12} {'lat':>11} {'lon':>11} {'alt m':>7} {'speed':>6} "
          f"{'acc m':>6} {'leg m':>7} {'course':>6} {'total m':>8}", file=out)
    pts = mission.local_points()
    total = 0.0
    prev = mission.home_xy()
    for i, (wp, p) in enumerate(zip(mission.waypoints, pts, strict=True)):
        leg = math.hypot(p[0] - prev[0], p[1] - prev[1])
        course = math.degrees(math.atan2(p[0] - prev[0], p[1] - prev[1])) % 360.0
        total += leg
        course_s = f"{course:>6.0f}" if leg >= 1.0 else f"{'-':>6}"
        print(f"{i:>3} {wp.name[:12]:<12} {wp.lat_deg:>11.6f} {wp.lon_deg:>11.6f} "
              f"{wp.alt_m:>7.1f} {mission.speed_of(i, limits):>6.1f} "
              f"{mission.acceptance_of(i):>6.0f} {leg:>7.0f} {course_s} {total:>8.0f}",
              file=out)
        prev = (p[0], p[1])
    print("(leg of waypoint 0 measured from home)", file=out)
    if mission.loop:
        leg = math.hypot(pts[0][0] - prev[0], pts[0][1] - prev[1])
        print(f"loop: back to waypoint 0, {leg:.0f} m", file=out)
    else:
        print(f"end: {mission.end}", file=out)
    print(f"loiter: radius {mission.loiter.radius_m:g} m, "
          f"{'cw' if mission.loiter.direction > 0 else 'ccw'}", file=out)
    if mission.geofence is not None:
        g = mission.geofence
        vert = (f", floor {g.floor_m:g} m" if g.floor_m is not None else "") + (
            f", ceiling {g.ceiling_m:g} m" if g.ceiling_m is not None else "")
        print(f"geofence: {len(g.polygon)} vertices{vert}", file=out)
    for note in mission.notes:
        print(f"note: {note}", file=out)
    problems = mission_problems(mission, limits)
    for line in problems:
        print(line, file=out)
    if not problems:
        print("checks: ok", file=out)
    if args.png:
        _draw(args, mission)
    return EXIT_BAD_INPUT if problems else EXIT_OK


def _draw(args: argparse.Namespace, mission: Mission) -> None:
    from supervisor.cli.mission_png import leg_footprints, render  # matplotlib when asked
    from supervisor.navigation.area import load_area

    area = load_area(args.area).local_polygon(mission.frame()) if args.area else None
    seen = leg_footprints(mission, args.swath) if args.swath else None
    png = render(mission, area=area, footprints=seen)
    Path(args.png).write_bytes(png)
    print(f"wrote {args.png}")
