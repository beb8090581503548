"""What a validated config assembles into, checked in one place.

``load_config`` checks the TOML file section by section; what a section means can depend on
other files (which entry of the formation file is this aircraft, the collision-avoidance
spheres that entry sets, the formation algorithm's parameters, the mission). :func:`assemble`
checks all of that, collecting every problem, and is what both ``supervisor check`` and
``Supervisor.__init__`` run: a config that checks is a config that starts, and one that does
not check never reaches the air with a traceback.

Home: every supervisor can be sent home (geofence, battery, operator, leader chain), so
one must come from ``aircraft.home``, the mission, or the first fix kept in the state
directory (:mod:`supervisor.home`); without any of them the config is refused.

Which formation entry is mine: the one named ``formation.drone`` (default ``aircraft.name``),
and its ``id`` must be ``aircraft.id`` (the id this aircraft is heard by on the radio). A name
that is not in the formation, or whose id differs, is a problem, not a guess.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from supervisor.avoidance import AvoidanceParams
from supervisor.config import Config, ConfigProblems
from supervisor.errors import ConfigError, SupervisorError
from supervisor.formation import FormationController, make_controller
from supervisor.formation.margins import AGE_MARGIN_PER_S
from supervisor.formation.spec import DroneSpec, FormationSpec, load_formation
from supervisor.gcs import keys
from supervisor.navigation.mission import Mission, load_mission

#: Collision-avoidance spheres (m) of an aircraft that flies no formation (the formation file
#: sets them per drone otherwise).
SOLO_PERSONAL_SPACE = 20.0
SOLO_EMERGENCY_SPACE = 10.0
#: ``avoidance.params`` keys that belong to the formation file, not the config.
FORMATION_OWNED = ("personal_space", "emergency_space")


@dataclass(frozen=True)
class Assembly:
    """A config's files and module parameters, all validated.

    ``me`` is this aircraft's entry in ``formation`` (None without a formation);
    ``gcs_key`` the ground link's signing key (``gcs.key_file``; None without one).
    """

    formation: FormationSpec | None
    me: DroneSpec | None
    mission: Mission | None
    controller: FormationController
    avoidance: AvoidanceParams
    gcs_key: bytes | None = None


def my_entry(formation: FormationSpec, config: Config) -> DroneSpec:
    """This aircraft's entry of ``formation``: the drone named ``config.formation_drone``,
    whose id must be ``config.aircraft_id``. Raises ``ConfigError`` naming the key."""
    name = config.formation_drone
    try:
        me = formation.drone(name)
    except KeyError:
        names = ", ".join(f"{d.name!r} (id {d.aircraft_id})" for d in formation.drones)
        raise ConfigError(f"{name!r} is not a drone of formation {formation.name} "
                          f"(drones: {names})", "formation.drone") from None
    if me.aircraft_id != config.aircraft_id:
        raise ConfigError(f"drone {name!r} of formation {formation.name} has id "
                          f"{me.aircraft_id}, but aircraft.id is {config.aircraft_id}",
                          "formation.drone")
    return me


def controller_params(config: Config) -> dict[str, Any]:
    """``formation.params`` with the defaults the supervisor adds: for ``predictive``, the
    ``[timeouts]`` leader ages (one notion of "stale" and "lost" for the controller and the
    rules' failsafes)."""
    params = dict(config.params.get("formation", {}))
    if config.algorithm == "predictive":
        params.setdefault("stale_after_s", config.timeouts.leader_stale_s)
        params.setdefault("lost_after_s", config.timeouts.leader_lost_s)
    return params


def avoidance_params(table: Mapping[str, Any], me: DroneSpec | None) -> AvoidanceParams:
    """``avoidance.params`` (the documented keys, angles as ``*_deg``) on top of the spheres of
    this aircraft's formation entry ``me`` and the supervisor's age margin.

    Peers are dead-reckoned from their time of validity with a turn-rate model; on the bench
    its error stays within a few metres at 3 s of age, so the age margin
    (``AGE_MARGIN_PER_S``) can be far below the module's stand-alone default without eating
    the slots' spacing."""
    for key in FORMATION_OWNED:
        if key in table:
            raise ConfigError("set per drone in the formation file (drones[].personal_space, "
                              f"emergency_space; without a formation {SOLO_PERSONAL_SPACE:g} m "
                              f"and {SOLO_EMERGENCY_SPACE:g} m)", f"avoidance.params.{key}")
    merged: dict[str, object] = {
        "personal_space": me.personal_space if me else SOLO_PERSONAL_SPACE,
        "emergency_space": me.emergency_space if me else SOLO_EMERGENCY_SPACE,
        "margin_per_second_of_age": AGE_MARGIN_PER_S,
    }
    merged.update(table)
    return AvoidanceParams.from_mapping(merged, "avoidance.params")


def _lines(exc: SupervisorError) -> list[str]:
    return list(getattr(exc, "problems", None) or [str(exc)])


def assemble(config: Config, *, formation: FormationSpec | None = None,
             mission: Mission | None = None) -> Assembly:
    """Load and check everything ``config`` names beyond its own file (``formation`` and
    ``mission`` given directly replace the config's files, as on the bench).

    Raises :class:`ConfigProblems` with one line per problem, each naming its file and key.
    """
    problems: list[str] = []
    src = str(config.source)
    if formation is None and config.formation_file is not None:
        try:
            formation = load_formation(config.formation_file)
        except SupervisorError as exc:
            problems.extend(_lines(exc))
    if mission is None and config.mission_file is not None:
        try:
            mission = load_mission(config.mission_file)
        except SupervisorError as exc:
            problems.extend(_lines(exc))
    if config.home is None and mission is None and config.state_dir is None:
        problems.append(
            f"{src}: aircraft.home: no home to return to: set aircraft.home, a mission (its "
            "home), or a state directory ([state] dir; under systemd its StateDirectory=) so "
            "that home, taken from the first GPS fix, survives a restart in the air")
    if formation is not None and not formation.has_leader:
        if mission is None:
            if config.mission_file is None:
                problems.append(f"{src}: mission.file: formation {formation.name} has a "
                                "virtual leader, which flies the mission: one is needed")
        elif mission.start_time_gps_s is None:
            problems.append(f"{mission.source or src}: start_time_gps_s: formation "
                            f"{formation.name} has a virtual leader: the mission must say "
                            "when it starts (GPS time of week, s)")
    me = None
    if formation is not None:
        try:
            me = my_entry(formation, config)
        except SupervisorError as exc:
            problems.append(f"{src}: {exc}")
    controller = None
    try:
        controller = make_controller(config.algorithm, config.limits, **controller_params(config))
    except SupervisorError as exc:
        problems.append(f"{src}: formation.params: {exc}")
    avoidance = None
    try:
        avoidance = avoidance_params(config.params.get("avoidance", {}), me)
    except SupervisorError as exc:
        problems.append(f"{src}: {exc}")
    gcs_key = None
    if config.gcs.key_file is not None:
        try:
            gcs_key = keys.load(config.gcs.key_file)
        except SupervisorError as exc:
            problems.append(f"{src}: {exc}")
    if problems:
        raise ConfigProblems(None, problems)
    assert controller is not None and avoidance is not None
    return Assembly(formation, me, mission, controller, avoidance, gcs_key)
