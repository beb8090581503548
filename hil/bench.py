"""The in-process, lock-step bench: N aircraft, their autopilots and supervisors, one radio.

Each aircraft has its own CAN bus (a :class:`hil.benchbus.BenchBus` channel: python-can's
bus interface, delivered by reference in lock step). On it sit the aircraft's
autopilot node (telemetry out, commands in), its supervisor (the very ``Supervisor`` that
``supervisor run`` drives) and the radio node. Everything steps on one simulated clock at
the supervisors' rate, so a run is deterministic for a seed and runs much faster than real
time. What is recorded: true states (metrics, trajectories), every frame on every bus
(candump logs), and each supervisor's decisions.
"""

from __future__ import annotations

import contextlib
import math
import random
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from itertools import count
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import can
from can.typechecking import CanFilter

from hil.announce import intent_source
from hil.benchbus import BenchBus
from hil.fdm import AircraftTruth
from hil.gps import GpsError
from hil.groundlink import check_gcs_url, load_gcs_key, system_id
from hil.nodes import AutopilotNode, OwnPlan, PlanLeg, RadioLink
from hil.preflight import check_flyable
from hil.runconfig import write_configs
from hil.scenario import AutopilotSettings, Scenario
from hil.weather import WindField
from supervisor.app import Supervisor
from supervisor.config import Config, parse_config
from supervisor.errors import ConfigError, MissionError, ScenarioError
from supervisor.formation.spec import VIRTUAL, FormationSpec, load_formation
from supervisor.formation.templates import KINDS, make_formation
from supervisor.formation.turns import leader_turn_limit
from supervisor.formation.virtual import make_virtual_leader
from supervisor.geodesy import LocalFrame
from supervisor.io.bus import BusConfig
from supervisor.io.codes import status_codes
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits, LocalState, Mode, OffboardLoss
from supervisor.navigation.mission import load_mission
from supervisor.navigation.plan import Home, Mission, Waypoint
from supervisor.navigation.virtual_leader import VirtualLeader

CONTROL_DT = 0.1
GPS_EPOCH_MS = 345_600_000  # Thursday 00:00 of a GPS week: far from the week rollover
_run_ids = count()


@dataclass
class Sample:
    """One aircraft at one instant, as recorded."""

    t: float
    aircraft: int
    x: float
    y: float
    z: float
    course: float
    speed: float
    mode: str
    module: str
    err_along: float = math.nan
    err_cross: float = math.nan
    err_up: float = math.nan
    leader_id: int | None = None
    """The leader this aircraft's supervisor follows (itself if it leads; None: no belief,
    e.g. a dead supervisor)."""
    role: str = ""
    """The supervisor's role: ``leader``, ``follower``, ``none``; empty when it is dead."""


@dataclass
class BenchResult:
    """The recorded run."""

    scenario: Scenario
    algorithm: str
    samples: list[Sample]
    names: dict[int, str]
    leader_id: int
    wall_s: float
    radio: dict[str, int]
    can_logs: list[Path] = field(default_factory=list)
    supervisor_counters: dict[int, dict[str, int]] = field(default_factory=dict)


class PointMassAdapter:
    """``hil.pointmass.PointMassAircraft`` behind the JSBSim wrapper's API (fast tests)."""

    def __init__(self, frame: LocalFrame, state: LocalState, limits: AircraftLimits) -> None:
        from hil.pointmass import PointMassAircraft

        self.frame = frame
        self.pm = PointMassAircraft(state, limits)
        self.t = state.t

    def set_targets(self, heading_rad: float | None, altitude_m: float | None,
                    speed_mps: float | None) -> None:
        self.pm.set_targets(heading_rad, None if altitude_m is None
                            else altitude_m - self.frame.alt0_m, speed_mps)

    def set_wind(self, north: float, east: float, down: float = 0.0) -> None:
        """The wind (m/s, where the air goes) from now on: ground velocity = air + wind."""
        self.pm.wind = (east, north)

    def run_for(self, seconds: float) -> None:
        n = max(1, round(seconds / 0.02))
        for _ in range(n):
            self.pm.step(seconds / n)
        self.t += seconds

    def state(self) -> AircraftTruth:

        s = self.pm.state(self.t)
        g = self.frame.to_geo(s)
        return AircraftTruth(self.t, g.lat_deg, g.lon_deg, g.alt_m, s.ground_speed, s.course,
                             s.vertical_speed, self.pm.airspeed, self.pm.bank, 0.0,
                             self.pm.heading, 0.5, 100.0, False)

    def shutdown(self) -> None:
        pass


def build_formation(sc: Scenario) -> FormationSpec:
    """The scenario's formation (a template, or a formation file); with
    ``virtual_leader``, the same formation around a virtual leader at the leader's place."""
    if sc.formation_file is not None:
        f = load_formation(sc.formation_file)
    else:
        assert sc.formation_kind is not None
        f = make_formation(sc.formation_kind, sc.count, sc.spacing,
                           altitude_step=sc.altitude_step, personal_space=sc.personal_space,
                           emergency_space=sc.emergency_space)
    f = with_offboard_losses(f, sc.autopilot)
    return f.with_virtual_leader() if sc.virtual_leader else f


def with_offboard_losses(f: FormationSpec, ap: AutopilotSettings) -> FormationSpec:
    """``f`` with every drone's ``offboard_loss`` what the bench's autopilot of that
    aircraft does (the fleet's formation file tells the truth about its autopilots)."""
    drones = tuple(replace(d, offboard_loss=OffboardLoss(
        ap.on_timeout_for(d.aircraft_id), ap.command_timeout_s, ap.loiter_radius_m, 1))
        for d in f.drones)
    return replace(f, drones=drones)


#: The aircraft id the bench records a virtual leader under (no aircraft has it: 0..15).
VIRTUAL_ID = 255
#: The virtual leader flies its last leg this much longer than the scenario (s), so it does
#: not start its end-of-route loiter inside the flight (its arcs cut the corners short).
VIRTUAL_OVERRUN_S = 120.0


def leader_mission(sc: Scenario) -> Mission:
    """The scenario's leader legs as the mission a virtual leader flies: home and the first
    waypoint at the start, one waypoint at the end of each leg (its heading, speed, duration
    and altitude), the last leg ``VIRTUAL_OVERRUN_S`` longer; it starts at the bench's time
    zero (``GPS_EPOCH_MS``). A leg's ``turn`` the long way or a ``turn_deg`` of 180 deg or
    more cannot be a waypoint's fly-by turn: ``ScenarioError``."""
    frame = LocalFrame(sc.lat, sc.lon, sc.alt)
    x = y = up = 0.0
    heading = sc.heading_deg
    points = [Waypoint(sc.lat, sc.lon, sc.alt, name="start")]
    for i, leg in enumerate(sc.legs):
        turn = leg.turn_deg if leg.turn_deg is not None else math.remainder(
            leg.heading_deg - heading, 360.0)
        if abs(turn) >= 180.0 or (leg.turn is not None and (turn > 0) != (leg.turn == "right")
                                  and abs(turn) > 1e-9):
            raise ScenarioError(f"leader.legs[{i}]: a virtual leader turns the short way "
                                "(a fly-by arc at the waypoint)", sc.source)
        heading = heading + turn
        v = leg.speed or sc.speed
        d = leg.duration_s + (VIRTUAL_OVERRUN_S if i == len(sc.legs) - 1 else 0.0)
        x += v * d * math.sin(math.radians(heading))
        y += v * d * math.cos(math.radians(heading))
        up = leg.altitude if leg.altitude is not None else up + leg.climb_rate * d
        lat, lon, _ = frame.to_lla(x, y, 0.0)
        points.append(Waypoint(float(lat), float(lon), sc.alt + up, speed=v, name=f"leg {i}"))
    return Mission(home=Home(sc.lat, sc.lon, sc.alt), waypoints=tuple(points),
                   default_speed=sc.speed, name=f"{sc.name} virtual leader",
                   source=f"<{sc.name} legs>", start_time_gps_s=GPS_EPOCH_MS / 1000.0)


def scenario_mission(sc: Scenario) -> Mission:
    """The mission of the scenario's ``[mission] file``; a file that does not load is a
    :class:`ScenarioError` naming the scenario and the mission's problem."""
    assert sc.mission_file is not None
    try:
        return load_mission(sc.mission_file)
    except MissionError as exc:
        raise ScenarioError(f"mission.file: {exc}", sc.source) from exc


def leg_turn_limits(sc: Scenario, formation: FormationSpec,
                    limits: AircraftLimits) -> list[float | None]:
    """The rate (rad/s) at which the leader's own plan turns onto each leg.

    ``formation`` (the default): the fastest turn every slot of the formation can fly at
    that leg's own speed in the scenario's strongest wind, from any side
    (:func:`leader_turn_limit`: into the wind the formation's ground course turns faster
    than the leader's heading; 0 where the formation cannot turn at all, which
    :func:`hil.preflight.check_flyable` refuses); ``autopilot``: no pacing, the
    autopilot turns at its bank limit (a leg with a set direction or a turn of 180 deg or
    more is paced at the bank-limited rate, so it goes the way it says); a number: that
    many degrees per second.
    """
    from hil.preflight import flight_conditions

    wind = flight_conditions(sc).wind_mps
    out: list[float | None] = []
    for leg in sc.legs:
        v = leg.speed or sc.speed
        if sc.leader_turn == "autopilot":
            directed = leg.turn is not None or (leg.turn_deg is not None
                                                and abs(leg.turn_deg) >= 180.0)
            out.append(0.9 * limits.max_turn_rate(v) if directed else None)
        elif isinstance(sc.leader_turn, float | int):
            out.append(math.radians(sc.leader_turn))
        else:
            out.append(leader_turn_limit(formation, limits, v, wind))
    return out


#: How long each flight model's autopilot takes to bring its heading round to a steady turn's
#: target (s), the ``heading_lead_s`` the predictive follower is set to, as an integrator
#: sets it for the autopilot on board: the JSBSim aircraft's heading hold trails a 4.3 deg/s
#: turn by about 2.7 s at 20 m/s; the point mass's heading lag is 1 s. With the JSBSim one at
#: the supervisor's default of 1 s every follower turned a few degrees late (v3 turn RMS 2.9 m
#: against 0.8 m; a 25 m V under link stress 16.5 m against 2.3 m).
HEADING_LAG_S = {"jsbsim": 2.7, "pointmass": 1.0}

#: The airspeed (m/s) each flight model's ``HEADING_LAG_S`` holds at (the follower's
#: ``heading_lead_speed``), 0 where the lag does not depend on speed. The JSBSim autopilot
#: banks 0.8 deg per degree of heading error, so it trails a turn by V / (0.8 g): an outer
#: follower at 22 m/s by 10 % more than its leader at 20 (with one fixed lead it flew
#: 1.1 m wide and 0.85 m behind its slot through a 90 deg turn). The point mass asks for a
#: turn rate of heading error over 1 s, whatever its speed.
HEADING_LAG_SPEED = {"jsbsim": 20.0, "pointmass": 0.0}


def supervisor_config_data(sc: Scenario, name: str, aircraft_id: int, channel: str,
                           algorithm: str) -> dict[str, dict[str, Any]]:
    """The config a bench aircraft's supervisor runs with, as TOML sections (the bench
    writes them next to its logs: ``hil.runconfig``)."""
    formation: dict[str, Any] = {"algorithm": algorithm}
    if algorithm == "predictive":
        formation["params"] = {"heading_lead_s": HEADING_LAG_S[sc.fdm]}
        if HEADING_LAG_SPEED[sc.fdm] > 0.0:
            formation["params"]["heading_lead_speed"] = HEADING_LAG_SPEED[sc.fdm]
    return {
        "aircraft": {"name": name, "id": aircraft_id, "home": [sc.lat, sc.lon, sc.alt]},
        "can": {"interface": "virtual", "channel": channel},
        "formation": formation,
        "loop": {"rate_hz": 1.0 / CONTROL_DT, "heartbeat_hz": 2.0, "own_state_hz": sc.radio_hz},
    }


def supervisor_config(sc: Scenario, name: str, aircraft_id: int, channel: str,
                      algorithm: str) -> Config:
    """The config a bench aircraft's supervisor runs with: the bench's, or with a
    ``[fleet] dir`` the aircraft's own bundle (:func:`fleet_config`)."""
    if sc.fleet_dir is not None:
        return fleet_config(sc, name, aircraft_id, channel, algorithm)
    return parse_config(supervisor_config_data(sc, name, aircraft_id, channel, algorithm),
                        Path(f"<bench {name}>"))


def fleet_config(sc: Scenario, name: str, aircraft_id: int, channel: str,
                 algorithm: str) -> Config:
    """Aircraft ``name``'s bundle config from the scenario's fleet directory, as
    ``supervisor fleet plan`` wrote it (its id, home, formation, mission and rules files),
    on the bench's bus and loop: only ``[can]``, ``[loop]`` and the formation algorithm's
    parameters are the bench's. A bundle that is missing, does not load or names another
    aircraft is a :class:`ScenarioError`."""
    assert sc.fleet_dir is not None
    path = sc.fleet_dir / f"aircraft-{name}" / "supervisor.toml"
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"fleet.dir: {path}: {exc}", sc.source) from exc
    bench = supervisor_config_data(sc, name, aircraft_id, channel, algorithm)
    data["can"] = bench["can"]
    data["loop"] = bench["loop"]
    data.setdefault("formation", {}).update(bench["formation"])
    try:
        cfg = parse_config(data, path)
    except ConfigError as exc:
        raise ScenarioError(f"fleet.dir: {exc}", sc.source) from exc
    if cfg.aircraft_id != aircraft_id or cfg.formation_drone != name:
        raise ScenarioError(f"fleet.dir: {path} is aircraft {cfg.formation_drone!r} id "
                            f"{cfg.aircraft_id}, the formation's {name!r} is id {aircraft_id}",
                            sc.source)
    return cfg


def slot_error(own: tuple[float, float, float], leader: tuple[float, float, float],
               course: float, along: float, cross: float, up: float
               ) -> tuple[float, float, float]:
    """Follower minus slot, in the leader's frame (along, cross-right, up)."""
    s, c = math.sin(course), math.cos(course)
    sx = leader[0] + along * s + cross * c
    sy = leader[1] + along * c - cross * s
    dx, dy, dz = own[0] - sx, own[1] - sy, own[2] - (leader[2] + up)
    return dx * s + dy * c, dx * c - dy * s, dz


def close_all(closers: list[Callable[[], None]]) -> None:
    """Call and drop every closer, last opened first; one that fails does not stop the
    rest (closing everything matters more than its error)."""
    while closers:
        fn = closers.pop()
        with contextlib.suppress(Exception):
            fn()


def leader_legs(sc: Scenario, rates: list[float | None] | None = None) -> list[PlanLeg]:
    """The scenario's leader legs as the autopilot's own plan takes them, each turning at
    its rate in ``rates`` (:func:`leg_turn_limits`; None: the plan's own pacing)."""
    legs, t0 = [], 0.0
    for i, leg in enumerate(sc.legs):
        w = rates[i] if rates is not None else None
        legs.append(PlanLeg(t0, math.radians(leg.heading_deg), leg.climb_rate,
                            leg.speed or sc.speed, leg.altitude, leg.turn,
                            None if leg.turn_deg is None else math.radians(leg.turn_deg),
                            w if w is not None and w > 0.0 else None))
        t0 += leg.duration_s
    return legs


def make_plan(sc: Scenario, formation: FormationSpec, limits: AircraftLimits,
              start_alt: float, rates: list[float | None] | None = None) -> OwnPlan:
    """The own plan every aircraft's autopilot carries: the scenario's leader legs as
    scheduled in time, from ``start_alt`` (m AMSL) and the start heading, each turn paced at
    its leg's own rate (``rates``, :func:`leg_turn_limits`: computed here if not given; a
    bench building a plan per aircraft computes them once)."""
    if rates is None:
        rates = leg_turn_limits(sc, formation, limits)
    return OwnPlan(leader_legs(sc, rates), start_alt,
                   start_heading=math.radians(sc.heading_deg))


def make_autopilot(sc: Scenario, ac: Any, io: IOManager, aircraft_id: int,
                   plan: OwnPlan | None) -> AutopilotNode:
    """The autopilot node of aircraft ``aircraft_id``, with the scenario's ``[autopilot]``
    command timeout and fall-back."""
    ap = sc.autopilot
    return AutopilotNode(ac, io, gps_epoch_ms=GPS_EPOCH_MS, plan=plan, lat0=sc.lat,
                         command_timeout_s=ap.command_timeout_s,
                         on_timeout=ap.on_timeout_for(aircraft_id),
                         loiter_radius_m=ap.loiter_radius_m, cruise_speed=sc.speed,
                         noise_seed=f"gps-noise-{sc.seed}-{aircraft_id}")


def apply_wind(aircraft: dict[int, Any], wind: WindField, t: float,
               pos: dict[int, tuple[float, float, float]]) -> None:
    """Set the scenario's wind at ``t`` on every aircraft model (before it steps): the
    wind everywhere, and the shared turbulence field where each aircraft is (``pos``: local
    east, north, up at ``t``)."""
    n, e, d = wind.at(t)
    for i, ac in aircraft.items():
        p = pos.get(i)
        tn, te, td = wind.turbulence_at(t, p[0], p[1]) if p is not None else (0.0, 0.0, 0.0)
        ac.set_wind(n + tn, e + te, d + td)


def start_state(sc: Scenario, formation: FormationSpec, aircraft_id: int) -> LocalState:
    """Where an aircraft starts (local frame): the leader at the origin, followers in their
    slot's neighbourhood, displaced back and to the outside by ``start_error_m``."""
    h0 = math.radians(sc.heading_deg)
    d = formation.drone_by_id(aircraft_id)
    if d is None:
        raise ValueError(f"aircraft {aircraft_id} is not in formation {formation.name!r}")
    x = y = z = 0.0
    if not d.is_leader:
        g = formation.slot_geometry(d.name)
        along = g.along - sc.start_error_m
        cross = g.cross + math.copysign(0.5 * sc.start_error_m, g.cross or 1)
        x = along * math.sin(h0) + cross * math.cos(h0)
        y = along * math.cos(h0) - cross * math.sin(h0)
        z = g.up
    return LocalState(x, y, z, sc.speed, h0, 0.0, 0.0)


def make_aircraft(sc: Scenario, frame: LocalFrame, state: LocalState, aircraft_id: int,
                  limits: AircraftLimits) -> Any:
    """The scenario's flight model for one aircraft (JSBSim or point mass) at ``state``,
    its autopilot targets set to fly on at the start heading, altitude and speed.
    The caller owns it: ``shutdown()`` when done."""
    geo = frame.to_geo(state)
    if sc.fdm == "jsbsim":
        from hil.fdm import JSBSimAircraft

        ac: Any = JSBSimAircraft(lat_deg=geo.lat_deg, lon_deg=geo.lon_deg, alt_m=geo.alt_m,
                                 heading_rad=state.course, speed_mps=sc.speed,
                                 wind_ned_mps=sc.wind_ned,
                                 turbulence=sc.turbulence if sc.turbulence_model == "jsbsim"
                                 else 0.0,
                                 seed=sc.seed * 100 + aircraft_id)
    else:
        ac = PointMassAdapter(frame, state, limits)
    try:
        ac.set_targets(state.course, geo.alt_m, sc.speed)
    except BaseException:
        ac.shutdown()
        raise
    return ac


def apply_gps_noise(autopilots: dict[int, AutopilotNode], sc: Scenario, t: float) -> None:
    """The scenario's faults on what the autopilots report, as they stand at ``t``: the
    ``gps_noise`` sigma (the largest of those active, ``at_s <= t < until_s``; none: 0),
    ``gps_fix_loss``, the ``battery_drain`` so far (``value`` %/s over the part of its
    interval flown), and the ``gps_error`` models (installed once; each is active in its own
    interval)."""
    for i, ap in autopilots.items():
        mine = [f for f in sc.faults if f.aircraft is None or f.aircraft == i]
        ap.gps_noise_m = max((f.value for f in mine if f.kind == "gps_noise"
                              and f.at_s <= t < f.until_s), default=0.0)
        ap.gps_fix_lost = any(f.kind == "gps_fix_loss" and f.at_s <= t < f.until_s
                              for f in mine)
        ap.battery_drained = sum(f.value * (min(t, f.until_s) - f.at_s) for f in mine
                                 if f.kind == "battery_drain" and t > f.at_s)
    for k, f in enumerate(sc.faults):
        if f.kind != "gps_error":
            continue
        for i, ap in autopilots.items():
            if (f.aircraft is None or f.aircraft == i) and \
                    not any(e.fault_index == k for e in ap.gps_errors):
                ap.gps_errors.append(gps_error(sc, k, i))


def gps_error(sc: Scenario, index: int, aircraft_id: int) -> GpsError:
    """The error model of fault ``sc.faults[index]`` (a ``gps_error``) for one aircraft;
    a ``bias_m`` points in a direction drawn from the seed, fault and aircraft."""
    f = sc.faults[index]
    rng = random.Random(f"gps-{sc.seed}-{index}-{aircraft_id}")
    a = rng.uniform(0.0, 2.0 * math.pi)
    bn = f.bias_north_m if f.bias_north_m is not None else (
        f.bias_m * math.cos(a) if f.bias_east_m is None else 0.0)
    be = f.bias_east_m if f.bias_east_m is not None else (
        f.bias_m * math.sin(a) if f.bias_north_m is None else 0.0)
    return GpsError(bias_north=bn, bias_east=be, random_walk=f.random_walk, noise=f.noise,
                    at_s=f.at_s, until_s=f.until_s, seed=rng.random(), fault_index=index)


def deployed_formation(sc: Scenario, formation: FormationSpec, aircraft_id: int
                       ) -> FormationSpec:
    """The formation aircraft ``aircraft_id``'s supervisor is started with: the scenario's,
    or under a ``config_mismatch`` fault the same slots at ``value`` times the spacing (the
    file of an earlier deployment), which its ``SUP_OwnConfig`` tells the others."""
    f = next((f for f in sc.faults if f.kind == "config_mismatch"
              and f.aircraft == aircraft_id), None)
    if f is None:
        return formation
    k = f.value
    slots = {n: replace(s, along=s.along * k, cross=s.cross * k,
                                    desired_distance=s.desired_distance * k,
                                    distance_min=s.distance_min * k,
                                    distance_max=s.distance_max * k)
             for n, s in formation.slots.items()}
    return replace(formation, slots=slots)


def apply_radio_faults(radio: RadioLink, sc: Scenario, leader_id: int) -> None:
    """The scenario's radio faults (blackouts, silenced aircraft) on ``radio``."""
    for f in sc.faults:
        if f.kind == "blackout":
            radio.blackouts.append((f.at_s, f.until_s))
        elif f.kind == "leader_lost":
            radio.silence(f.aircraft if f.aircraft is not None else leader_id, f.at_s,
                          f.until_s)


class Bench:
    """One scenario flown in-process, lock-step.

    ``algorithm`` overrides the scenario's formation algorithm (``compare`` flies both).
    ``log_dir`` receives one candump-format CAN log per bus. ``gcs`` is a ground-link URL
    (``udpout:127.0.0.1:14550``): every supervisor streams to it as its own MAVLink system
    (``aircraft id + 1``) and takes its commands, and ``run`` is paced to real time so a
    ground station watches the flight live (``pace`` False: as fast as it goes, for tests).
    ``gcs_key``: the fleet's signing key file (``supervisor gcs keygen``): commands,
    parameter sets and uploads are then accepted only signed with it (without it: unsigned,
    with a warning). A URL the aircraft cannot share (``udpin:``, a serial radio, with more
    than one aircraft) is refused: ``hil.groundlink``.
    ``state_dir``: each supervisor's state directory is ``state_dir/aircraftN`` (made if
    missing), where it keeps what is uploaded from the ground and takes it back at the next
    bench run, as a restarted supervisor does (``supervisor.gcs.route_store``).
    """

    def __init__(self, scenario: Scenario, *, algorithm: str | None = None,
                 log_dir: Path | None = None, gcs: str | None = None,
                 pace: bool | None = None, state_dir: Path | None = None,
                 gcs_key: Path | None = None) -> None:
        self.sc = scenario
        self.gcs_url = gcs
        self.pace = gcs is not None if pace is None else pace
        self.algorithm = algorithm or scenario.algorithm
        self.log_dir = log_dir
        if scenario.fleet_dir is not None:
            from supervisor.fleet.check import check_fleet

            problems = check_fleet(scenario.fleet_dir)
            if problems:  # the fleet would not be deployed like this: nor flown
                raise ScenarioError("fleet.dir: " + "; ".join(problems), scenario.source)
        self.formation = build_formation(scenario)
        self.gcs_key_file = gcs_key
        self._gcs_key: bytes | None = None
        if gcs is not None:
            check_gcs_url(gcs, len(self.formation.drones))
            if gcs_key is not None:
                self._gcs_key = load_gcs_key(gcs_key)
        elif gcs_key is not None:
            raise ConfigError("a signing key needs a ground link (--gcs URL)", "--gcs-key")
        self.frame = LocalFrame(scenario.lat, scenario.lon, scenario.alt)
        self.t = 0.0
        self.rng = random.Random(scenario.seed)
        self._closers: list[Callable[[], None]] = []
        run = next(_run_ids)
        lead = self.formation.leader()
        self.mission: Mission | None = None
        #: the virtual leader the supervisors compute, in the bench's frame: what
        #: their slot errors are measured against
        self.reference: VirtualLeader | None = None
        limits = AircraftLimits()
        if scenario.mission_file is not None:
            self.mission = scenario_mission(scenario)
        if lead is None:
            if self.mission is None:
                self.mission = leader_mission(scenario)
            self.reference = make_virtual_leader(self.mission, self.formation, limits,
                                                 self.frame)
            self.leader_id = VIRTUAL_ID
        else:
            self.leader_id = lead.aircraft_id
        self.names = {d.aircraft_id: d.name for d in self.formation.drones}
        if lead is None:
            self.names[VIRTUAL_ID] = VIRTUAL
        self.aircraft: dict[int, Any] = {}
        self.autopilots: dict[int, AutopilotNode] = {}
        self.supervisors: dict[int, Supervisor] = {}
        self.sup_io: dict[int, IOManager] = {}
        self._dead: set[int] = set()  # supervisors inside a kill_supervisor fault
        radio_io: dict[int, IOManager] = {}
        self.recorders: dict[int, tuple[can.BusABC, Any]] = {}
        check_flyable(scenario, limits)
        self.wind = WindField(scenario)
        #: every aircraft's position (local east, north, up) at the last step, where the
        #: turbulence field is sampled for the next one
        self._pos: dict[int, tuple[float, float, float]] = {}
        rates = leg_turn_limits(scenario, self.formation, limits)
        try:
            for d in self.formation.drones:
                i = d.aircraft_id
                channel = f"bench{run}-{i}"
                state = start_state(scenario, self.formation, i)
                geo = self.frame.to_geo(state)
                ac = make_aircraft(scenario, self.frame, state, i, limits)
                self._closers.append(ac.shutdown)
                self.aircraft[i] = ac
                ap_io = self._io(channel, ("SUP_Command",))
                plan = make_plan(scenario, self.formation, limits, geo.alt_m, rates)
                self.autopilots[i] = make_autopilot(scenario, ac, ap_io, i, plan)
                radio_io[i] = self._io(channel, ("SUP_OwnPosition", "SUP_OwnMotion",
                                                 "SUP_OwnIntent", "SUP_OwnConfig"))
                sio = self._io(channel)
                self.sup_io[i] = sio
                cfg = supervisor_config(scenario, d.name, i, channel, self.algorithm)
                if state_dir is not None:
                    own_dir = state_dir / f"aircraft{i}"
                    own_dir.mkdir(parents=True, exist_ok=True)
                    cfg = replace(cfg, state_dir=own_dir)
                # a fleet's supervisors load their bundles' own files, as on the aircraft
                fleet = scenario.fleet_dir is not None
                sup = Supervisor(cfg, sio, formation=None if fleet else deployed_formation(
                                     scenario, self.formation, i),
                                 mission=None if fleet else self.mission,
                                 gcs=self._ground_station(i, cfg.loop_hz))
                self._closers.append(sup.shutdown)
                self.supervisors[i] = sup
                if d.is_leader:  # the leader flying legs announces its turns
                    sup.intent_source = intent_source(self.autopilots[i],
                                                      scenario.leader_intent)
                # one flying a mission route announces its own (honestly: "lie" is the
                # legs' test of distrust)
                sup.announce_route = scenario.leader_intent != "off"
                if log_dir is not None:
                    rec = BenchBus(channel)
                    log_dir.mkdir(parents=True, exist_ok=True)
                    writer = can.CanutilsLogWriter(log_dir / f"can-{d.name}.log",
                                                   channel=f"vcan{i}")
                    self.recorders[i] = (rec, writer)
                    self._closers.append(rec.shutdown)
                    self._closers.append(writer.stop)
            if log_dir is not None:
                # what a replay of the logs needs: each supervisor's config and formation
                write_configs(log_dir, self.formation, {
                    d.name: supervisor_config_data(scenario, d.name, d.aircraft_id,
                                                   f"vcan{d.aircraft_id}", self.algorithm)
                    for d in self.formation.drones},
                    comment=f"written by hil-bench for scenario {scenario.name}: the config "
                            "this aircraft's supervisor flew with (for supervisor replay)")
            self._radio_io = radio_io
            self._op_seq = 0
            self._op_codes = {name: code for code, name in
                              status_codes(Contract.load()).operator.items()}
            self.radio = RadioLink(radio_io, latency_s=scenario.latency_s,
                                   jitter_s=scenario.jitter_s, loss=scenario.loss,
                                   range_m=scenario.range_m, seed=scenario.seed)
            apply_radio_faults(self.radio, scenario, self.leader_id)
        except BaseException:
            self.shutdown()
            raise

    def clock(self) -> float:
        """The bench's simulated time (s)."""
        return self.t

    def _io(self, channel: str, accept: tuple[str, ...] | None = None) -> IOManager:
        """An IO manager on ``channel``; ``accept`` names the only frames the node takes
        (its controller's acceptance filter, as a real autopilot or radio modem has):
        the rest never reach its decoder."""
        contract = Contract.load()
        filters: list[CanFilter] | None = None if accept is None else [
            {"can_id": contract.frame_id(n), "can_mask": 0x7FF, "extended": False}
            for n in accept]
        bus = BenchBus(channel, can_filters=filters)
        self._closers.append(bus.shutdown)  # injected: the manager leaves it open
        io = IOManager(contract, BusConfig("bench", channel), clock=self.clock,
                       threaded=False, bus=bus)
        io.start()
        self._closers.append(io.shutdown)
        return io

    def _faults_at(self, t: float) -> None:
        apply_gps_noise(self.autopilots, self.sc, t)
        self._operator_at(t)

    def _operator_at(self, t: float) -> None:
        """Send the ``[[operator]]`` commands due in ``(t - CONTROL_DT, t]`` on every
        aircraft's bus, as its ground radio would (E2E by the contract's encoder)."""
        for ev in self.sc.operator:
            if not t - CONTROL_DT < ev.at_s <= t:
                continue
            self._op_seq += 1
            argument, target = 0, 255
            if ev.command == "change-formation":
                assert ev.formation is not None
                argument = KINDS.index(ev.formation)
            elif ev.command == "change-leader":
                assert ev.aircraft is not None
                argument = ev.aircraft
            elif ev.aircraft is not None:
                target = ev.aircraft
            code = self._op_codes[ev.command]
            for io in self._radio_io.values():
                for _ in range(3):
                    io.send("GND_OperatorCommand", {"Command": code, "TargetAircraft": target,
                                                    "Argument": argument,
                                                    "Sequence": self._op_seq % 65536})

    def _alive(self, i: int, t: float) -> bool:
        return not any(f.kind == "kill_supervisor" and f.aircraft == i and f.at_s <= t < f.until_s
                       for f in self.sc.faults)

    def _ground_station(self, aircraft_id: int, loop_hz: float) -> Any:
        """The ground link of aircraft ``aircraft_id`` when the bench has one (else None)."""
        if self.gcs_url is None:
            return None
        from supervisor.gcs.settings import GcsSettings
        from supervisor.gcs.station import GroundStation

        return GroundStation(GcsSettings(enabled=True, url=self.gcs_url,
                                         system_id=system_id(aircraft_id),
                                         key_file=self.gcs_key_file, max_rate_hz=loop_hz),
                             key=self._gcs_key)

    def run(self, progress: Callable[[float], None] | None = None) -> BenchResult:
        """Fly the scenario to its end; returns the recorded samples. Paced to real time
        (the wall clock, in the bench runner only) when ``pace``."""
        samples: list[Sample] = []
        steps = self.steps
        wall0 = time.perf_counter()
        for k in range(steps + 1):
            if self.pace:
                ahead = wall0 + k * CONTROL_DT - time.perf_counter()
                if ahead > 0:
                    time.sleep(ahead)
            self.step(k, samples)
            if progress is not None and k % 50 == 0:
                progress(k / steps)
        if progress is not None:
            progress(1.0)
        return self.result(samples, time.perf_counter() - wall0)

    @property
    def steps(self) -> int:
        """Control steps in the scenario (``step`` runs ``0..steps``)."""
        return round(self.sc.duration_s / CONTROL_DT)

    def step(self, k: int, samples: list[Sample]) -> None:
        """Control step ``k``: advance the aircraft to ``k * CONTROL_DT`` (step 0 only
        samples the start), send telemetry, move the radio, tick every supervisor, apply
        its command, and append the true states to ``samples``."""
        self.t = k * CONTROL_DT
        t = self.t
        self._faults_at(t)
        if k > 0:
            apply_wind(self.aircraft, self.wind, t - CONTROL_DT, self._pos)
            for ac in self.aircraft.values():
                ac.run_for(CONTROL_DT)
        truth = {i: ac.state() for i, ac in self.aircraft.items()}
        pos = {i: self._enu(s) for i, s in truth.items()}
        self._pos = pos
        for ap in self.autopilots.values():
            ap.send_telemetry(t)
        self.radio.step(t, pos)
        for i, sup in self.supervisors.items():
            sio = self.sup_io[i]
            sio.poll()
            if self._alive(i, t):
                if i in self._dead:
                    # back from kill_supervisor: a new process, its alive counters from 0
                    self._dead.discard(i)
                    sio.contract.reset_transmitters()
                sup.tick(t)
            else:
                self._dead.add(i)
        for ap in self.autopilots.values():
            ap.io.poll()
            ap.apply_commands(t)
        self._record(t, truth, pos, samples)
        self._drain_recorders(t)

    def result(self, samples: list[Sample], wall_s: float) -> BenchResult:
        """The run's record, from the samples ``step`` appended."""
        return BenchResult(self.sc, self.algorithm, samples, self.names, self.leader_id,
                           wall_s, dict(self.radio.stats),
                           [self.log_dir / f"can-{n}.log" for n in self.names.values()]
                           if self.log_dir else [],
                           {i: {**s.io.counters, **s.intents.counters,
                                **s.config_watch.counters}
                            for i, s in self.supervisors.items()})

    def _enu(self, s: Any) -> tuple[float, float, float]:
        e, n, u = self.frame.to_enu(s.lat_deg, s.lon_deg, s.alt_m)
        return float(e), float(n), float(u)

    def _record(self, t: float, truth: dict[int, Any], pos: dict[int, tuple[float, float, float]],
                out: list[Sample]) -> None:
        if self.reference is not None:
            self._record_virtual(t, truth, pos, out)
            return
        for i, s in truth.items():
            sup = self.supervisors[i]
            r = sup.last if self._alive(i, t) else None
            mode = r.mode.value if r is not None else Mode.UNATTENDED.value
            module = r.module.value if r is not None else "none"
            smp = Sample(t, i, *pos[i], s.course, s.ground_speed, mode, module)
            lead = sup.leader_id
            if r is not None:
                smp.leader_id, smp.role = lead, sup.role
            if lead is not None and lead != i and lead in truth and sup.formation is not None:
                me = sup.formation.drone_by_id(i)
                if me is not None:
                    try:
                        g = sup.formation.slot_geometry(me.name)
                    except Exception:
                        g = None
                    if g is not None:
                        smp.err_along, smp.err_cross, smp.err_up = slot_error(
                            pos[i], pos[lead], truth[lead].course, g.along, g.cross, g.up)
            out.append(smp)

    def _record_virtual(self, t: float, truth: dict[int, Any],
                        pos: dict[int, tuple[float, float, float]], out: list[Sample]) -> None:
        """Samples of a virtual-leader flight: the virtual leader itself (``VIRTUAL_ID``, as
        every supervisor computes it) and each aircraft with its slot error against it."""
        assert self.reference is not None
        vl = self.reference.state_at(GPS_EPOCH_MS / 1000.0 + t)
        # its altitude AMSL, as the supervisors fly it, in the frame's up as the aircraft's
        # positions are (a chord between waypoints would be off by the Earth's curvature)
        lat, lon, _ = self.frame.to_lla(vl.x, vl.y, 0.0)
        vl = replace(vl, z=self._enu(SimpleNamespace(lat_deg=lat, lon_deg=lon, alt_m=vl.z))[2])
        out.append(Sample(t, VIRTUAL_ID, vl.x, vl.y, vl.z, vl.course, vl.ground_speed,
                          Mode.NAVIGATION.value, "navigation", leader_id=VIRTUAL_ID,
                          role="leader"))
        for i, s in truth.items():
            sup = self.supervisors[i]
            r = sup.last if self._alive(i, t) else None
            smp = Sample(t, i, *pos[i], s.course, s.ground_speed,
                         r.mode.value if r is not None else Mode.UNATTENDED.value,
                         r.module.value if r is not None else "none")
            if r is not None:
                smp.leader_id, smp.role = VIRTUAL_ID, sup.role
            g = sup.formation.slot_geometry(self.names[i]) if sup.formation else None
            if g is not None:
                smp.err_along, smp.err_cross, smp.err_up = slot_error(
                    pos[i], (vl.x, vl.y, vl.z), vl.course, g.along, g.cross, g.up)
            out.append(smp)

    def _drain_recorders(self, t: float) -> None:
        for rec, writer in self.recorders.values():
            while (msg := rec.recv(0.0)) is not None:
                # frames are shared by reference on the bench bus: stamp a copy
                writer.on_message_received(can.Message(
                    timestamp=t, arbitration_id=msg.arbitration_id, data=msg.data,
                    is_extended_id=msg.is_extended_id, dlc=msg.dlc,
                    is_error_frame=msg.is_error_frame))

    def shutdown(self) -> None:
        """Close every bus, supervisor, simulator and log (idempotent)."""
        close_all(self._closers)

    def __enter__(self) -> Bench:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

