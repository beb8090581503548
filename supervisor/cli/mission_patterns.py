"""``supervisor mission survey|square|orbit|racetrack``: write a mission from a pattern.

Each action plans the pattern for a formation (a formation file, or a template kind and
count; none: one aircraft) and a sensor (a camera or a swath), prints a summary and writes
the mission (``--out``, our TOML format), optionally a QGroundControl ``.plan`` (``--plan``)
and a picture (``--png``). Every input problem is one line naming the file or option and
exits 2 before anything is written.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from supervisor.errors import ConfigError, MissionError
from supervisor.formation.spec import FormationSpec, load_formation
from supervisor.formation.templates import KINDS, make_formation
from supervisor.model import AircraftLimits
from supervisor.navigation.area import load_area
from supervisor.navigation.formation_pass import pattern_speed, slot_spacing_for
from supervisor.navigation.mission_write import mission_plan, mission_toml
from supervisor.navigation.pattern_missions import (
    FENCE_MARGIN_M,
    PatternMission,
    orbit_mission,
    racetrack_mission,
    square_mission,
    survey_mission,
)
from supervisor.navigation.plan import Home, MissionFileError
from supervisor.navigation.sensor import Sensor, camera, swath
from supervisor.navigation.survey import swath_strips

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{what} must be {n} comma-separated numbers, "
                                         f"not {text!r}")
    return vals


def register(sub: Any, limit_args: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add the pattern actions to ``supervisor mission``'s subparsers ``sub``."""
    survey = sub.add_parser("survey", help="survey an area (area TOML file) with a formation",
                            description="Lanes over the area spaced from the sensor "
                                        "footprint, side overlap and the formation's swath.")
    survey.add_argument("area", metavar="AREA", help="area TOML file (polygon, ground_alt)")
    survey.add_argument("--angle", type=float, metavar="DEG",
                        help="lanes' course, degrees (default: fewest turns)")
    survey.add_argument("--turns", choices=("skip", "bulb"), default="skip",
                        help="between lanes closer than two turn radii: skip lanes "
                             "(default), or fly each lane in turn with bulb turns")
    survey.add_argument("--lead-in", type=float, metavar="M",
                        help="straight flown before each lane (default: two turn radii)")
    square = sub.add_parser("square", help="expanding-square search, first leg into the wind")
    square.add_argument("--legs", type=int, default=8, help="number of legs (default 8)")
    square.add_argument("--wind-from", type=float, default=0.0, metavar="DEG",
                        help="direction the wind blows from, degrees (default 0)")
    square.add_argument("--track-spacing", type=float, metavar="M",
                        help="distance between tracks (default: the formation's lane "
                             "spacing for the sensor)")
    orbit = sub.add_parser("orbit", help="orbit a point (loiter at the end of the route)")
    orbit.add_argument("--radius", type=float, metavar="M",
                       help="orbit radius (default: the formation's turn radius)")
    race = sub.add_parser("racetrack", help="racetrack about a point (looped route)")
    race.add_argument("--course", type=float, default=0.0, metavar="DEG",
                      help="course of the first straight, degrees (default 0)")
    race.add_argument("--length", type=float, default=1000.0, metavar="M",
                      help="length of the straights (default 1000)")
    race.add_argument("--radius", type=float, metavar="M",
                      help="turn radius (default: the formation's)")
    for p in (square, orbit, race):
        p.add_argument("--home", type=lambda s: _floats(s, 3, "--home"), required=True,
                       metavar="LAT,LON,ALT", help="home (launch point), ALT m AMSL")
        p.add_argument("--centre", type=lambda s: _floats(s, 2, "--centre"), required=True,
                       metavar="LAT,LON", help="the pattern's centre (datum)")
    for p in (orbit, race):
        p.add_argument("--ccw", action="store_true", help="turn left (default: right)")
    for p, func in ((survey, run_survey), (square, run_square), (orbit, run_orbit),
                    (race, run_racetrack)):
        g = p.add_argument_group("formation")
        g.add_argument("--formation", metavar="FILE", help="formation JSON file")
        g.add_argument("--kind", choices=KINDS, help="formation template kind")
        g.add_argument("--count", type=int, default=3, help="aircraft in the template (3)")
        g.add_argument("--spacing", type=float, metavar="M",
                       help="template spacing (default: slots one footprint less the "
                            "overlap apart across the track)")
        if p is not orbit and p is not race:
            s = p.add_argument_group("sensor")
            s.add_argument("--swath", type=float, metavar="M", help="swath width across")
            s.add_argument("--camera", type=lambda v: _floats(v, 3, "--camera"),
                           metavar="W,H,F", help="sensor width, height and focal length, mm")
            s.add_argument("--overlap", type=float, default=0.2,
                           help="side overlap, fraction of a footprint (default 0.2)")
        p.add_argument("--alt", type=float, required=True, metavar="M",
                       help="flying altitude, m AMSL")
        p.add_argument("--speed", type=float, metavar="M/S",
                       help="leader airspeed (default: the middle of the airframe's range)")
        p.add_argument("--wind-speed", type=float, default=0.0, metavar="M/S",
                       help="wind to plan the turns for (default 0)")
        p.add_argument("--fence-margin", type=float, default=FENCE_MARGIN_M, metavar="M",
                       help=f"generated fence beyond the widest turn (default "
                            f"{FENCE_MARGIN_M:g})")
        p.add_argument("--floor", type=float, metavar="M", help="fence floor, m AMSL")
        p.add_argument("--ceiling", type=float, metavar="M", help="fence ceiling, m AMSL")
        p.add_argument("--out", required=True, metavar="FILE", help="mission TOML to write")
        p.add_argument("--plan", metavar="FILE", help="also write a QGroundControl .plan")
        p.add_argument("--png", metavar="FILE", help="also draw route, area and footprints")
        limit_args(p)
        p.set_defaults(func=func)


def _limits(args: argparse.Namespace) -> AircraftLimits:
    d = AircraftLimits()
    return AircraftLimits(min_speed=args.min_speed, cruise_speed=d.cruise_speed,
                          max_speed=args.max_speed, max_bank=d.max_bank,
                          max_climb_rate=args.max_climb_rate, max_sink_rate=args.max_sink_rate)


def _sensor(args: argparse.Namespace) -> Sensor:
    if (args.swath is None) == (args.camera is None):
        raise MissionError("give the sensor as exactly one of --swath M or --camera W,H,F")
    return swath(args.swath) if args.swath is not None else camera(*args.camera)


def _formation(args: argparse.Namespace, footprint: float | None, overlap: float
               ) -> FormationSpec | None:
    if args.formation and args.kind:
        raise MissionError("give --formation FILE or --kind, not both")
    if args.formation:
        return load_formation(args.formation)
    if not args.kind:
        return None
    spacing = args.spacing
    if spacing is None:
        if footprint is None:
            raise MissionError("--spacing is needed with --kind for a pattern without a "
                               "sensor")
        spacing = slot_spacing_for(footprint, overlap, args.kind)
    return make_formation(args.kind, args.count, spacing)


def _speed(args: argparse.Namespace, limits: AircraftLimits) -> float:
    v = pattern_speed(limits) if args.speed is None else args.speed
    if not (math.isfinite(v) and limits.min_speed <= v <= limits.max_speed):
        raise MissionError(f"--speed {v:g} m/s is outside the airframe's "
                           f"{limits.min_speed:g}..{limits.max_speed:g} m/s")
    return v


def _write(args: argparse.Namespace, pm: PatternMission, comment: str) -> int:
    texts = {args.out: mission_toml(pm.data, comment)}
    if args.plan:
        texts[args.plan] = json.dumps(mission_plan(pm.mission), indent=2) + "\n"
    png = None
    if args.png:
        from supervisor.cli.mission_png import render  # matplotlib only when asked
        seen = (swath_strips([[p.area_start, p.area_end] for p in pm.survey.passes],
                             pm.survey.sweep.width) if pm.survey else None)
        png = render(pm.mission, area=pm.area, footprints=seen)
    for path, text in texts.items():
        Path(path).write_text(text, encoding="utf-8")
    if png is not None:
        Path(args.png).write_bytes(png)
    for line in pm.summary:
        print(line)
    print(f"wrote {', '.join([*texts, *([args.png] if args.png else [])])}")
    return EXIT_OK


def _guard(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def wrapped(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except MissionFileError as exc:
            raise MissionError(exc.problems[0]) from exc
        except ConfigError:
            raise
        except ValueError as exc:  # a frame or number the geometry rejects
            raise MissionError(str(exc)) from exc
    wrapped.__doc__ = run.__doc__
    return wrapped


@_guard
def run_survey(args: argparse.Namespace) -> int:
    """Plan and write a survey of the area file."""
    limits = _limits(args)
    area = load_area(args.area)
    sensor = _sensor(args)
    across, _ = sensor.footprint(args.alt - area.ground_alt_m)
    formation = _formation(args, across, args.overlap)
    pm = survey_mission(area, formation, limits, sensor, args.alt,
                        side_overlap=args.overlap, angle_deg=args.angle,
                        speed=_speed(args, limits), wind_speed=args.wind_speed,
                        lead_in=args.lead_in, fence_margin=args.fence_margin,
                        floor=args.floor, ceiling=args.ceiling, out_name=args.out,
                        turns=args.turns)
    return _write(args, pm, f"survey of {args.area} (supervisor mission survey)")


@_guard
def run_square(args: argparse.Namespace) -> int:
    """Plan and write an expanding-square search."""
    limits = _limits(args)
    sensor = _sensor(args)
    home = Home(*args.home)
    across, _ = sensor.footprint(args.alt - home.alt_m)
    formation = _formation(args, across, args.overlap)
    pm = square_mission(home, args.centre, formation, limits, sensor, args.alt,
                        legs=args.legs, wind_from_deg=args.wind_from,
                        speed=_speed(args, limits), wind_speed=args.wind_speed,
                        side_overlap=args.overlap, spacing=args.track_spacing,
                        fence_margin=args.fence_margin, floor=args.floor,
                        ceiling=args.ceiling, out_name=args.out)
    return _write(args, pm, "expanding square (supervisor mission square)")


@_guard
def run_orbit(args: argparse.Namespace) -> int:
    """Plan and write an orbit."""
    limits = _limits(args)
    pm = orbit_mission(Home(*args.home), args.centre, _formation(args, None, 0.0), limits,
                       args.alt, radius=args.radius, speed=_speed(args, limits),
                       clockwise=not args.ccw, wind_speed=args.wind_speed,
                       fence_margin=args.fence_margin, floor=args.floor,
                       ceiling=args.ceiling, out_name=args.out)
    return _write(args, pm, "orbit (supervisor mission orbit)")


@_guard
def run_racetrack(args: argparse.Namespace) -> int:
    """Plan and write a racetrack."""
    limits = _limits(args)
    pm = racetrack_mission(Home(*args.home), args.centre, _formation(args, None, 0.0),
                           limits, args.alt, course_deg=args.course, length=args.length,
                           radius=args.radius, speed=_speed(args, limits),
                           clockwise=not args.ccw, wind_speed=args.wind_speed,
                           fence_margin=args.fence_margin, floor=args.floor,
                           ceiling=args.ceiling, out_name=args.out)
    return _write(args, pm, "racetrack (supervisor mission racetrack)")
