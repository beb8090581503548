"""The mission's types, shared by its loaders (TOML, QGroundControl), the geofence and
guidance: home, waypoints, the fence, loiter defaults and the validated mission itself.

A module of their own so that ``mission`` (the TOML format), ``qgc`` (the ``.plan`` format),
``validation`` (the checks every loader shares) and ``geofence`` depend on them and not on
one another.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from supervisor.errors import MissionError
from supervisor.geodesy import LocalFrame
from supervisor.model import AircraftLimits

END_ACTIONS = ("loiter", "return_home", "land")
#: Waypoints closer than this (m) to the previous one are duplicates.
DUPLICATE_DISTANCE_M = 1.0
#: Every waypoint must be within this distance of home (m): the local tangent frame and the
#: radio link of a small UAV fleet are not meant for more.
MAX_RANGE_M = 100_000.0
ALT_RANGE_M = (-500.0, 12_000.0)
DEFAULT_ACCEPTANCE_RADIUS_M = 30.0
DEFAULT_LOITER_RADIUS_M = 80.0


class MissionFileError(MissionError):
    """A mission file has one or more problems; ``problems`` holds one line each.

    ``str()`` is a single line (problems joined with ``"; "``) so the CLI's one-line error
    rule holds; ``supervisor mission check`` prints ``problems`` one per line.
    """

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True, slots=True)
class Home:
    """The home (launch) point; also the origin of the mission's local frame."""

    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One route point. ``speed`` (m/s) is flown on the leg *towards* this waypoint."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    speed: float | None = None
    acceptance_radius: float | None = None
    name: str = ""


@dataclass(frozen=True, slots=True)
class GeofenceSpec:
    """An inclusion polygon ``[(lat_deg, lon_deg), ...]`` with optional floor/ceiling (m AMSL)."""

    polygon: tuple[tuple[float, float], ...]
    floor_m: float | None = None
    ceiling_m: float | None = None


@dataclass(frozen=True, slots=True)
class LoiterSpec:
    """Loiter defaults: radius (m) and direction (+1 clockwise, -1 counter-clockwise)."""

    radius_m: float = DEFAULT_LOITER_RADIUS_M
    direction: int = 1


@dataclass(frozen=True)
class Mission:
    """A validated mission. Build with :func:`load_mission` or :func:`parse_mission`."""

    home: Home
    waypoints: tuple[Waypoint, ...]
    default_speed: float | None = None
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS_M
    loop: bool = False
    end: str = "loiter"
    loiter: LoiterSpec = field(default_factory=LoiterSpec)
    geofence: GeofenceSpec | None = None
    name: str = ""
    source: str = ""
    #: Rally points ``(lat, lon, alt AMSL)`` (imported from QGroundControl), for failsafes.
    rally_points: tuple[tuple[float, float, float], ...] = ()
    #: What an importer changed or skipped, one line each (e.g. skipped DO_ commands).
    notes: tuple[str, ...] = ()
    #: GPS time of week (s) at which a virtual leader is at the first waypoint (the fleet's
    #: shared start, ``supervisor.navigation.virtual_leader``); None: no virtual leader.
    start_time_gps_s: float | None = None

    def frame(self) -> LocalFrame:
        """The local ENU frame at home, in which the route's geometry is computed."""
        return LocalFrame(self.home.lat_deg, self.home.lon_deg, self.home.alt_m)

    def speed_of(self, index: int, limits: AircraftLimits) -> float:
        """Speed (m/s) on the leg towards waypoint ``index``, clamped to the limits."""
        wp = self.waypoints[index]
        v = wp.speed if wp.speed is not None else self.default_speed
        if v is None:
            v = limits.cruise_speed
        return min(max(v, limits.min_speed), limits.max_speed)

    def acceptance_of(self, index: int) -> float:
        """Acceptance radius (m) of waypoint ``index``."""
        r = self.waypoints[index].acceptance_radius
        return self.acceptance_radius if r is None else r

    def local_points(self, frame: LocalFrame | None = None) -> list[tuple[float, float, float]]:
        """Waypoints as local ENU ``(x, y, z)`` in ``frame`` (default: the home frame)."""
        fr = frame or self.frame()
        out = []
        for wp in self.waypoints:
            e, n, u = fr.to_enu(wp.lat_deg, wp.lon_deg, wp.alt_m)
            out.append((float(e), float(n), float(u)))
        return out

    def home_xy(self, frame: LocalFrame | None = None) -> tuple[float, float]:
        """Home as local ``(x, y)`` in ``frame`` (default: the home frame, i.e. the origin)."""
        fr = frame or self.frame()
        e, n, _ = fr.to_enu(self.home.lat_deg, self.home.lon_deg, self.home.alt_m)
        return float(e), float(n)


# -- problems, collected --------------------------------------------------------------
class Problems:
    """Every problem of one file, each ``FILE: where: why``; raised together."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.items: list[str] = []

    def add(self, where: str, why: str) -> None:
        self.items.append(f"{self.source}: {where}: {why}" if where else f"{self.source}: {why}")

    def raise_if_any(self) -> None:
        if self.items:
            raise MissionFileError(self.items)
