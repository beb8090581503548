"""Navigation: missions, route following, loiter, return home, geofence, virtual leader.

Used by the leader (its own route), by failsafes (loiter, return home, the fence) and, with
``has_leader: false``, by every follower to compute the shared virtual leader.
"""

from supervisor.navigation.geofence import Geofence, polygon_problems
from supervisor.navigation.guidance import (
    GuidanceParams,
    NavOutput,
    RouteFollower,
    WaypointPassed,
    loiter,
    loiter_heading,
    loiter_radius,
    min_turn_radius,
    return_home,
)
from supervisor.navigation.mission import (
    GeofenceSpec,
    Home,
    LoiterSpec,
    Mission,
    MissionFileError,
    Waypoint,
    load_mission,
    load_toml_mission,
    parse_mission,
    validate_mission,
)
from supervisor.navigation.qgc import load_qgc_plan, parse_qgc_plan
from supervisor.navigation.virtual_leader import VirtualLeader

__all__ = [
    "Geofence",
    "GeofenceSpec",
    "GuidanceParams",
    "Home",
    "LoiterSpec",
    "Mission",
    "MissionFileError",
    "NavOutput",
    "RouteFollower",
    "VirtualLeader",
    "Waypoint",
    "WaypointPassed",
    "load_mission",
    "load_qgc_plan",
    "load_toml_mission",
    "loiter",
    "loiter_heading",
    "loiter_radius",
    "min_turn_radius",
    "parse_mission",
    "parse_qgc_plan",
    "polygon_problems",
    "return_home",
    "validate_mission",
]
