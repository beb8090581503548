"""A formation with a virtual leader (``has_leader: false``): every aircraft a follower of
the same point, computed on board from the shared mission and GPS time.

:func:`make_virtual_leader` is the one recipe, so aircraft (and the bench, which measures
slot errors against the same point) that hold the same mission, formation and aircraft
limits compute bit-identical leaders without a word on the radio. The point flies the
mission's route from ``start_time_gps_s`` (``supervisor.navigation.virtual_leader``); its
turns are arcs of the radius at which the formation's slots can follow, the rate a real
leader of the same formation paces its turns at (``supervisor.formation.turns``).
"""

from __future__ import annotations

from collections.abc import Iterable

from supervisor.errors import ConfigError
from supervisor.formation.spec import FormationSpec
from supervisor.formation.turns import leader_turn_limit
from supervisor.geodesy import LocalFrame
from supervisor.model import AircraftLimits
from supervisor.navigation.plan import Mission
from supervisor.navigation.virtual_leader import VirtualLeader


def virtual_turn_radius(formation: FormationSpec, limits: AircraftLimits,
                        speeds: Iterable[float]) -> float | None:
    """The virtual leader's arc radius (m): at each route speed ``v`` the formation's
    turn-rate limit ``w`` gives ``v / w``; the largest. None if the formation sets no limit
    (the virtual leader's own default applies)."""
    radii = []
    for v in sorted(set(speeds)):
        w = leader_turn_limit(formation, limits, v)
        if w is not None and w > 0.0:
            radii.append(v / w)
    return max(radii) if radii else None


def make_virtual_leader(mission: Mission, formation: FormationSpec, limits: AircraftLimits,
                        frame: LocalFrame, *, amsl: bool = True) -> VirtualLeader:
    """The virtual leader of ``formation`` flying ``mission`` in ``frame`` (``amsl``: its
    ``z`` the altitude AMSL, as the supervisor's states; else the frame's up, as the
    bench's). ``ConfigError`` when the mission has no shared start time."""
    if mission.start_time_gps_s is None:
        raise ConfigError("a virtual-leader formation needs the mission's start_time_gps_s "
                          "(the GPS time of week at which the virtual leader is at the first "
                          "waypoint)", mission.source or "mission")
    speeds = [mission.speed_of(i, limits) for i in range(len(mission.waypoints))]
    return VirtualLeader(mission, frame, mission.start_time_gps_s, limits=limits,
                         turn_radius=virtual_turn_radius(formation, limits, speeds), amsl=amsl)
