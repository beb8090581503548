"""The full path, CAN frame to CAN frame: telemetry, peers and operator commands in, the rule
engine's arbitration out as ``SUP_Command`` and ``SUP_Status``.

A real :class:`supervisor.app.Supervisor` runs on a python-can virtual channel with its IO
manager in lock-step mode (``threaded=False``) and a simulated clock. A second endpoint on the
same channel plays the autopilot (``AP_*`` telemetry), the radio (``RADIO_PeerPosition``/
``RADIO_PeerMotion`` of the other aircraft) and the ground station (``GND_OperatorCommand``,
sent three times per command as the DBC says, E2E counter and CRC by ``Contract.encode``).
Every assertion is on frames decoded from the bus with the contract: module and mode codes,
the ``InControl``/``Hold*`` flags and the heading/altitude/speed targets.

Geometry: the local frame is the configured home; x east, y north (m). The formation is the
shipped ``v_3`` (aircraft 0 leads; this supervisor is aircraft 1, drone "2", whose slot is
35.4 m behind and 35.4 m right of the leader; aircraft 2, drone "3", mirrors it on the left;
personal space 15 m, emergency space 5 m).
"""

from __future__ import annotations

import itertools
import logging
import math
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import pytest

from supervisor.app import Supervisor
from supervisor.config import parse_config
from supervisor.faults import fault_signals
from supervisor.formation.spec import FormationSpec
from supervisor.formation.templates import KINDS
from supervisor.formation.turns import formation_turn_rate
from supervisor.geodesy import LocalFrame
from supervisor.io.bus import BusConfig
from supervisor.io.codes import shipped_codes
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits, LocalState, Mode, Module, SupState
from supervisor.navigation.guidance import clamp_speed, loiter_radius
from supervisor.navigation.mission import Mission, parse_mission

DATA = Path(__file__).resolve().parents[1] / "supervisor" / "data"
MODULE_CODES, MODE_CODES = shipped_codes().module, shipped_codes().mode
RULES_DIR = Path(__file__).resolve().parents[1] / "rules"
HOME = (45.0, 25.0, 300.0)  # lat, lon, alt (m AMSL): the local frame's origin
GPS_EPOCH_MS = 345_600_000  # far from the GPS week rollover
DT = 0.1  # the control period the test ticks at (s)
ALT = 300.0
SPEED = 20.0
SLOT_ALONG = -35.35533905932738  # drone "2"'s slot behind the leader (v_3)
SLOT_CROSS = 35.35533905932738  # and to its right

# operator command codes of GND_OperatorCommand.Command (see supervisor.io.codes)
AGENT_ON, AGENT_OFF, RETURN_HOME, CHANGE_FORMATION, CHANGE_LEADER, RESUME = 1, 2, 3, 4, 5, 6
# SUP_Status.Role
ROLE_LEADER, ROLE_FOLLOWER = 1, 2

_channels = itertools.count()


def bearing_deg(dx: float, dy: float) -> float:
    """True bearing (deg, clockwise from north) of the vector (east, north)."""
    return math.degrees(math.atan2(dx, dy)) % 360.0


def angle_diff(a: float, b: float) -> float:
    """``a - b`` in degrees, wrapped to [-180, 180)."""
    return (a - b + 180.0) % 360.0 - 180.0


@dataclass
class Frames:
    """The supervisor's frames of one tick, decoded with the contract."""

    command: dict[str, float]
    status: dict[str, float] | None  # the heartbeat runs at 2 Hz: not every tick has one
    all: dict[str, list[dict[str, float]]] = field(default_factory=dict)

    @property
    def heading(self) -> float:
        return self.command["TargetHeading"]

    @property
    def in_control(self) -> bool:
        return bool(self.command["InControl"])


@dataclass
class Aircraft:
    """An aircraft the test plays: where it is and how it flies (local m, deg, m/s)."""

    x: float
    y: float
    course: float = 0.0
    speed: float = SPEED
    alt: float = ALT

    def fly(self, dt: float) -> None:
        h = math.radians(self.course)
        self.x += self.speed * dt * math.sin(h)
        self.y += self.speed * dt * math.cos(h)


class Rig:
    """A supervisor on its own virtual CAN channel, and the test's endpoint on the same one.

    ``t`` is the simulated clock (s) that both the supervisor's IO manager and the frames'
    GPS times of validity are taken from.
    """

    def __init__(self, *, aircraft_id: int = 1, formation: FormationSpec | None = None,
                 mission: Mission | None = None, timeouts: dict[str, float] | None = None,
                 rules_dir: Path | None = None,
                 extra: dict[str, Any] | None = None) -> None:
        self.t = 0.0
        channel = f"fullpath-{next(_channels)}"
        raw: dict[str, Any] = {
            "aircraft": {"name": str(aircraft_id + 1), "id": aircraft_id, "home": list(HOME)},
            "can": {"interface": "virtual", "channel": channel},
            "loop": {"rate_hz": 1.0 / DT},
        }
        if timeouts:
            raw["timeouts"] = timeouts
        if rules_dir is not None:
            raw["rules"] = {"dir": str(rules_dir)}
        raw.update(extra or {})  # more config sections ([gcs] in test_gcs.py)
        # the test's aircraft turn at once (``Flight.follow_commands``) and report exact
        # fixes: no position filter to smooth them (``supervisor.posfilter``; its mean of two
        # velocities is for a real turn, and lagged a step's instant turn by 0.5 m)
        raw["state"] = {"position_tau_s": 0.0, **raw.get("state", {})}
        self.config = parse_config(raw, Path("<fullpath test>"))
        self.io = IOManager(Contract.load(), BusConfig("virtual", channel), clock=self.clock,
                            threaded=False)
        self.bus: can.BusABC | None = None
        self.sup: Supervisor | None = None
        try:
            assert self.io.start()
            self.sup = Supervisor(self.config, self.io, formation=formation, mission=mission)
            self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        except BaseException:
            self.close()
            raise
        # the test side's own contract: its own E2E transmit and receive counters
        self.contract = Contract.load()
        self.frame = LocalFrame(*HOME)
        self._op_seq = 0
        self.received: list[str] = []

    def clock(self) -> float:
        return self.t

    def close(self) -> None:
        if self.sup is not None:
            self.sup.shutdown()
        self.io.shutdown()
        if self.bus is not None:
            self.bus.shutdown()

    # -- the test's side of the bus ---------------------------------------------------
    def send(self, name: str, values: dict[str, float]) -> None:
        frame_id, data = self.contract.encode(name, self.contract.clamp(name, values))
        assert self.bus is not None
        self.bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))

    def gps_ms(self, t: float) -> int:
        return round(GPS_EPOCH_MS + t * 1000.0)

    def _latlon(self, a: Aircraft) -> dict[str, float]:
        lat, lon, _ = self.frame.to_lla(a.x, a.y, 0.0)
        return {"Latitude": float(lat), "Longitude": float(lon)}

    def autopilot(self, own: Aircraft, battery: float = 90.0) -> None:
        """One telemetry sample of this aircraft (AP_Status last: it closes the sample)."""
        self.send("AP_Position", self._latlon(own))
        self.send("AP_Kinematics", {"Altitude": own.alt, "GroundSpeed": own.speed,
                                    "Course": own.course % 360.0, "VerticalSpeed": 0.0})
        self.send("AP_Attitude", {"Roll": 0.0, "Pitch": 0.0, "TrueHeading": own.course % 360.0,
                                  "Airspeed": own.speed})
        self.send("AP_Status", {"GpsTimeOfWeek": self.gps_ms(self.t), "AutopilotMode": 4,
                                "GpsFix": 3, "Armed": 1, "BatteryPercent": battery,
                                "BatteryVoltage": 16.0})

    def radio(self, peer_id: int, a: Aircraft) -> None:
        """A peer's broadcast, valid now (the radio delivers it without delay)."""
        pos, mot = self.contract.peer_frame_names(peer_id)
        self.send(pos, self._latlon(a))
        self.send(mot, {"Altitude": a.alt, "GroundSpeed": a.speed, "Course": a.course % 360.0,
                        "TimeOfValidity": self.gps_ms(self.t) % 65536})

    def operator(self, command: int, argument: int = 0, target: int = 255) -> None:
        """A ground-station command, repeated three times with one sequence number."""
        self._op_seq += 1
        for _ in range(3):
            self.send("GND_OperatorCommand", {"Command": command, "TargetAircraft": target,
                                              "Argument": argument, "Sequence": self._op_seq})

    def tick(self) -> Frames:
        """The supervisor's control step at ``t``; its frames, decoded and E2E-checked."""
        assert self.sup is not None and self.bus is not None
        self.io.poll()
        self.sup.tick(self.t)
        got: dict[str, list[dict[str, float]]] = {}
        while (msg := self.bus.recv(0.0)) is not None:
            spec, values = self.contract.decode(msg.arbitration_id, msg.data,
                                                is_extended_id=msg.is_extended_id)
            got.setdefault(spec.message.name, []).append(values)
        commands = got.get("SUP_Command", [])
        assert len(commands) == 1, f"t={self.t:.1f}: expected one SUP_Command, got {got}"
        status = got.get("SUP_Status")
        return Frames(commands[0], status[-1] if status else None, got)


@pytest.fixture
def rig_factory() -> Iterator[Any]:
    rigs: list[Rig] = []

    def make(**kwargs: Any) -> Rig:
        rig = Rig(**kwargs)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


class Flight:
    """Lock-step flight: the leader (aircraft 0) and aircraft 2 fly north at 20 m/s; this
    aircraft is wherever the test puts it. ``heard`` says which aircraft the radio still
    delivers; ``own_telemetry`` whether the autopilot still sends."""

    def __init__(self, rig: Rig, own: Aircraft, leader: Aircraft | None = None,
                 others: dict[int, Aircraft] | None = None, *, follow_commands: bool = False
                 ) -> None:
        self.rig = rig
        self.own = own
        self.peers: dict[int, Aircraft] = {}
        if leader is not None:
            self.peers[0] = leader
        self.peers.update(others or {})
        self.heard = set(self.peers)
        self.own_telemetry = True
        self.follow_commands = follow_commands
        self.last: Frames | None = None
        self.last_status: dict[str, float] | None = None

    def step(self) -> Frames:
        """Send this instant's frames, tick, then advance everyone by one period."""
        rig = self.rig
        if self.own_telemetry:
            rig.autopilot(self.own)
        for pid in sorted(self.heard):
            rig.radio(pid, self.peers[pid])
        f = rig.tick()
        self.last = f
        if f.status is not None:
            self.last_status = f.status
        if self.follow_commands and f.in_control and f.command["HoldHeading"]:
            self.own.course = f.heading  # an autopilot that turns at once: enough here
        self.own.fly(DT)
        for a in self.peers.values():
            a.fly(DT)
        rig.t = round(rig.t + DT, 9)
        return f

    def run(self, seconds: float) -> list[tuple[float, Frames]]:
        out = []
        for _ in range(round(seconds / DT)):
            t = self.rig.t
            out.append((t, self.step()))
        return out

    def status(self) -> dict[str, float]:
        """The latest heartbeat (at most 0.5 s old)."""
        assert self.last_status is not None, "no SUP_Status received yet"
        return self.last_status


def slot_of(leader: Aircraft, along: float = SLOT_ALONG, cross: float = SLOT_CROSS
            ) -> tuple[float, float]:
    """Where a slot ``along``/``cross`` (m, cross positive right) of ``leader`` is now."""
    h = math.radians(leader.course)
    return (leader.x + along * math.sin(h) + cross * math.cos(h),
            leader.y + along * math.cos(h) - cross * math.sin(h))


def in_formation_flight(rig: Rig, *, own_offset: tuple[float, float] = (0.0, 0.0),
                        course: float = 0.0, north: float = 200.0,
                        follow_commands: bool = False) -> Flight:
    """The v_3 formation flying ``course``, this aircraft in its slot plus ``own_offset``
    (east, north m), aircraft 2 in its slot."""
    leader = Aircraft(0.0, north, course)
    x, y = slot_of(leader)
    own = Aircraft(x + own_offset[0], y + own_offset[1], course)
    left = Aircraft(*slot_of(leader, cross=-SLOT_CROSS), course)
    return Flight(rig, own, leader, {2: left}, follow_commands=follow_commands)


def assert_status(status: dict[str, float], *, module: Module, mode: Mode,
                  state: SupState | None = None) -> None:
    assert (status["ActiveModule"], status["FormationMode"]) == (
        MODULE_CODES[module], MODE_CODES[mode]), status
    if state is not None:
        assert status["SupState"] == int(state), status


FAULTS = fault_signals(Contract.load().by_name["SUP_Status"])


def fault(status: dict[str, float], name: str) -> bool:
    """Whether fault ``name`` is set in a decoded heartbeat (its DBC signal)."""
    return status[FAULTS[name]] == 1


# ====================================================================== arbitration cases
def test_peer_in_emergency_space_gives_collision_avoidance_turning_away(
        rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.MAINTAIN)
    # aircraft 2 cuts in: 3 m to our right (east), same altitude, same course
    intruder = flight.peers[2]
    intruder.x, intruder.y = flight.own.x + 3.0, flight.own.y
    # a jump the state manager trusts once a second state agrees; then a heartbeat
    flight.run(0.6)
    f = flight.last
    assert f is not None and f.in_control and f.command["HoldHeading"] == 1
    assert_status(flight.status(), module=Module.COLLISION_AVOIDANCE,
                  mode=Mode.COLLISION_AVOIDANCE, state=SupState.ACTIVE)
    assert fault(flight.status(), "collision_avoidance")
    # away from the peer: the commanded heading points to the west half (the peer is east)
    to_peer = bearing_deg(intruder.x - flight.own.x, intruder.y - flight.own.y)
    assert abs(angle_diff(f.heading, to_peer)) > 90.0 + 5.0, (f.heading, to_peer)


def test_peer_in_personal_space_gives_a_blend(rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    # aircraft 2 flies 10 m to our right: inside personal space (15 m), outside emergency (5 m)
    peer = flight.peers[2]
    peer.x, peer.y = flight.own.x + 10.0, flight.own.y
    flight.run(0.6)  # a heartbeat included
    f = flight.last
    assert f is not None and f.in_control
    assert_status(flight.status(), module=Module.BLEND, mode=Mode.COLLISION_AVOIDANCE,
                  state=SupState.ACTIVE)
    to_peer = bearing_deg(peer.x - flight.own.x, peer.y - flight.own.y)
    assert abs(angle_diff(f.heading, to_peer)) > 90.0, (f.heading, to_peer)


def test_follower_far_from_its_slot_synchronizes_towards_it(rig_factory: Any,
                                                             v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    # 200 m behind the slot and 100 m left of it (still well clear of aircraft 2)
    flight = in_formation_flight(rig, own_offset=(-40.0, -200.0))
    flight.run(0.6)
    f = flight.last
    assert f is not None and f.in_control
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.SYNCHRONIZATION,
                  state=SupState.ACTIVE)
    slot_x = flight.peers[0].x + SLOT_CROSS
    slot_y = flight.peers[0].y + SLOT_ALONG
    to_slot = bearing_deg(slot_x - flight.own.x, slot_y - flight.own.y)
    # steer to the slot's side (right of north), and fly faster than the leader to catch up
    assert 0.0 < f.heading < 90.0, f.heading
    assert abs(angle_diff(f.heading, to_slot)) < 45.0, (f.heading, to_slot)
    assert f.command["HoldSpeed"] == 1 and f.command["TargetSpeed"] > SPEED + 1.0


def test_follower_in_its_slot_maintains_leader_heading_and_speed(rig_factory: Any,
                                                                  v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    f = flight.last
    assert f is not None and f.in_control
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.MAINTAIN,
                  state=SupState.ACTIVE)
    assert abs(angle_diff(f.heading, 0.0)) < 3.0
    assert f.command["TargetSpeed"] == pytest.approx(SPEED, abs=1.0)
    assert f.command["TargetAltitude"] == pytest.approx(ALT, abs=1.0)
    assert flight.status()["LeaderId"] == 0 and flight.status()["Role"] == ROLE_FOLLOWER


WAYPOINT = (1000.0, 3000.0)  # east, north (m) of home


#: The speed ``_mission`` is flown at: the leader paces its turns at the formation's limit
#: for it (the limit depends on speed).
MISSION_SPEED = 22.0


def _turn_limit(formation: FormationSpec) -> float:
    slots = [formation.slot_geometry(d.name) for d in formation.followers()]
    return formation_turn_rate(slots, AircraftLimits(), MISSION_SPEED)


def _mission() -> Mission:
    frame = LocalFrame(*HOME)
    lat, lon, _ = frame.to_lla(WAYPOINT[0], WAYPOINT[1], 0.0)
    return parse_mission({
        "name": "north-north-east", "default_speed": MISSION_SPEED,
        "home": {"lat": HOME[0], "lon": HOME[1], "alt": HOME[2]},
        "waypoints": [{"lat": float(lat), "lon": float(lon), "alt": 350.0}],
    }, "<nne>")


@pytest.mark.parametrize("who", ["leader", "no formation"])
def test_leader_or_no_formation_flies_navigation(rig_factory: Any, v3: FormationSpec,
                                                 who: str) -> None:
    if who == "leader":
        rig = rig_factory(aircraft_id=0, formation=v3, mission=_mission())
        own = Aircraft(0.0, 0.0)
        flight = Flight(rig, own, None, {1: Aircraft(SLOT_CROSS, SLOT_ALONG),
                                         2: Aircraft(-SLOT_CROSS, SLOT_ALONG)},
                        follow_commands=True)
    else:
        rig = rig_factory(aircraft_id=1, formation=None, mission=_mission())
        flight = Flight(rig, Aircraft(0.0, 0.0), follow_commands=True)
    rows = flight.run(6.0)
    f = flight.last
    assert f is not None and f.in_control
    assert_status(flight.status(), module=Module.NAVIGATION, mode=Mode.NAVIGATION,
                  state=SupState.ACTIVE)
    assert flight.status()["Role"] == (ROLE_LEADER if who == "leader" else 0)
    steps = [abs(angle_diff(b.heading, a.heading)) for (_, a), (_, b) in
             itertools.pairwise(rows) if a.in_control and b.in_control]
    if who == "leader":
        # a formation leader turns no faster than its followers can follow
        limit = math.degrees(_turn_limit(v3)) * DT
        assert max(steps) <= limit + 0.02, (max(steps), limit)
        assert max(steps) > 0.5 * limit  # and does turn, at that pace
    else:  # alone: onto the course to the waypoint at once
        first = next(f for _, f in rows if f.in_control)
        assert abs(angle_diff(first.heading, bearing_deg(*WAYPOINT))) < 3.0
    # straight for the waypoint, at its altitude and the mission's speed
    to_wp = bearing_deg(WAYPOINT[0] - flight.own.x, WAYPOINT[1] - flight.own.y)
    assert abs(angle_diff(f.heading, to_wp)) < 6.0, (f.heading, to_wp)  # + cross-track
    assert abs(angle_diff(f.heading, 0.0)) > 10.0  # not merely the course it flew
    assert f.command["TargetAltitude"] == pytest.approx(350.0, abs=0.5)
    assert f.command["TargetSpeed"] == pytest.approx(22.0, abs=0.1)


# ====================================================================== operator overrides
def test_operator_agent_off_releases_and_says_so_then_agent_on_resumes(
        rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(0.6)
    assert flight.last is not None and flight.last.in_control
    rig.operator(AGENT_OFF, target=1)
    f = flight.step()
    assert not f.in_control
    assert (f.command["HoldHeading"], f.command["HoldAltitude"], f.command["HoldSpeed"]) == (
        0, 0, 0)
    flight.run(0.6)
    st = flight.status()
    assert st["SupState"] == int(SupState.AGENT_OFF) and fault(st, "agent_off")
    assert flight.last is not None and not flight.last.in_control
    # a command for another aircraft is not ours
    rig.operator(AGENT_ON, target=2)
    assert not flight.step().in_control
    rig.operator(AGENT_ON, target=1)
    flight.step()
    f = flight.step()
    assert f.in_control
    flight.run(0.6)
    st = flight.status()
    assert st["SupState"] == int(SupState.ACTIVE) and not fault(st, "agent_off")
    assert_status(st, module=Module.FORMATION, mode=Mode.MAINTAIN)


def test_a_restarted_ground_station_is_heard_from_its_first_frame(
        rig_factory: Any, v3: FormationSpec) -> None:
    """Issue 11: the ground station restarts (alive counters and sequence numbers from the
    start) and sends agent-off once, no retransmission: it is heard. A replay of its old
    agent-on is still refused."""
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(0.6)
    rig.operator(AGENT_OFF, target=1)
    flight.run(0.3)
    rig.operator(AGENT_ON, target=1)
    flight.run(3.0)
    assert flight.last is not None and flight.last.in_control
    old_on = rig.contract.encode("GND_OperatorCommand", {
        "Command": AGENT_ON, "TargetAircraft": 1, "Argument": 0, "Sequence": 2})
    rig.contract = Contract.load()  # the restarted station: counters from 0
    rig._op_seq = 0
    rig.send("GND_OperatorCommand", {"Command": AGENT_OFF, "TargetAircraft": 1,
                                     "Argument": 0, "Sequence": 1})
    assert not flight.step().in_control
    flight.run(3.0)
    rig.bus.send(can.Message(arbitration_id=old_on[0], data=old_on[1], is_extended_id=False))
    flight.run(3.0)
    assert flight.last is not None and not flight.last.in_control
    assert rig.sup is not None and rig.sup.engine.faults.replayed_commands == 1


def test_mode_and_control_changes_are_info_lines(rig_factory: Any, v3: FormationSpec,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    """Issue 11: the journal says what the aircraft did: one INFO line per change of state,
    mode, module or control, not one per tick."""
    caplog.set_level(logging.INFO, logger="supervisor")
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    rig.operator(AGENT_OFF, target=1)
    flight.run(1.0)
    flight.own_telemetry = False
    rig.operator(AGENT_ON, target=1)
    flight.run(3.0)
    lines = [r.getMessage() for r in caplog.records
             if r.name == "supervisor" and r.levelno == logging.INFO]
    assert any("active, mode maintain, module formation, in control" in x for x in lines), lines
    assert any(x.startswith("aircraft 1: agent_off") and "control released" in x
               for x in lines), lines
    assert any("failsafe" in x and "control released" in x for x in lines), lines
    assert len(lines) < 12, lines  # changes, not ticks (50 ticks here)


def test_operator_return_home_heads_home(rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(0.6)
    rig.operator(RETURN_HOME)
    flight.run(0.6)
    f = flight.last
    assert f is not None and f.in_control
    assert_status(flight.status(), module=Module.FAILSAFE, mode=Mode.FAILSAFE,
                  state=SupState.FAILSAFE)
    to_home = bearing_deg(-flight.own.x, -flight.own.y)
    assert abs(angle_diff(f.heading, to_home)) < 20.0, (f.heading, to_home)
    # latched: still going home seconds later, until "resume"
    flight.run(2.0)
    assert_status(flight.status(), module=Module.FAILSAFE, mode=Mode.FAILSAFE)
    rig.operator(RESUME)
    flight.run(0.6)
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.MAINTAIN,
                  state=SupState.ACTIVE)


def test_operator_change_formation_flies_the_new_slot(rig_factory: Any,
                                                       v3: FormationSpec) -> None:
    """``Argument`` is the formation index (DBC comment); read here as an index into
    ``supervisor.formation.templates.KINDS`` with the current count and spacing. In line
    astern drone "2" flies straight behind the leader: from its V slot (right rear) it must
    steer left of the leader's course."""
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    before = flight.last
    assert before is not None and abs(angle_diff(before.heading, 0.0)) < 3.0
    rig.operator(CHANGE_FORMATION, argument=KINDS.index("line_astern"))
    flight.run(0.6)
    f = flight.last
    assert f is not None and f.in_control
    assert angle_diff(f.heading, 0.0) < -5.0, (
        f"after CHANGE_FORMATION to line astern the follower still steers {f.heading:.1f} deg "
        "(its V slot), not towards the slot behind the leader")
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.SYNCHRONIZATION)


def test_operator_change_formation_to_an_unknown_index_keeps_the_formation(
        rig_factory: Any, v3: FormationSpec, caplog: pytest.LogCaptureFixture) -> None:
    """A bad index from the ground is counted and logged in one line; the formation, the
    slot and the command stay as they were."""
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    assert rig.sup is not None
    before = rig.sup.formation
    rig.operator(CHANGE_FORMATION, argument=len(KINDS) + 2)
    with caplog.at_level("WARNING", logger="supervisor"):
        flight.run(0.6)
    assert rig.sup.formation is before
    assert rig.sup.counters["formation_change_rejected"] >= 1
    assert any(f"change formation {len(KINDS) + 2} ignored: index not in" in r.getMessage()
               for r in caplog.records)
    f = flight.last
    assert f is not None and f.in_control and abs(angle_diff(f.heading, 0.0)) < 3.0
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.MAINTAIN)


def test_operator_change_leader_reforms_around_the_new_leader(rig_factory: Any,
                                                               v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    # aircraft 2 flies 100 m ahead of its V slot: irrelevant while aircraft 0 leads
    flight.peers[2].y += 100.0
    flight.run(1.0)
    assert_status(flight.status(), module=Module.FORMATION, mode=Mode.MAINTAIN)
    assert flight.status()["LeaderId"] == 0
    rig.operator(CHANGE_LEADER, argument=2)
    flight.run(0.6)
    st = flight.status()
    assert st["LeaderId"] == 2 and st["Role"] == ROLE_FOLLOWER
    # re-formed around aircraft 2 our slot is abreast of it, now 100 m ahead of us: catch up
    f = flight.last
    assert f is not None and f.in_control
    assert_status(st, module=Module.FORMATION, mode=Mode.SYNCHRONIZATION)
    assert f.command["TargetSpeed"] > SPEED + 1.0


def test_operator_change_leader_to_self_takes_the_lead(rig_factory: Any,
                                                        v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3, mission=_mission())
    # flying its commands (a leader that did not would drift off the route's first leg
    # and be steered back across it)
    flight = in_formation_flight(rig, follow_commands=True)
    flight.run(1.0)
    rig.operator(CHANGE_LEADER, argument=1)
    flight.run(15.0)  # turning onto the route at the formation's pace
    st = flight.status()
    assert st["LeaderId"] == 1 and st["Role"] == ROLE_LEADER
    # the operator's choice: not blind, no join layer (the route's altitude)
    assert rig.sup is not None and rig.sup._lead_layer == 0.0
    assert_status(st, module=Module.NAVIGATION, mode=Mode.NAVIGATION, state=SupState.ACTIVE)
    f = flight.last
    assert f is not None and f.in_control
    to_wp = bearing_deg(WAYPOINT[0] - flight.own.x, WAYPOINT[1] - flight.own.y)
    assert abs(angle_diff(f.heading, to_wp)) < 10.0, (f.heading, to_wp)


def test_operator_change_leader_is_not_undone_by_the_rank_rule(rig_factory: Any,
                                                               v3: FormationSpec) -> None:
    """The operator's change-leader re-ranks: with the old leader still heard, the "best-
    ranked aircraft heard leads" rule keeps the chosen leader."""
    rig = rig_factory(formation=v3, timeouts={"rejoin_confirm_s": 0.5})
    flight = in_formation_flight(rig)
    flight.run(1.0)
    rig.operator(CHANGE_LEADER, argument=2)
    flight.run(10.0)
    st = flight.status()
    assert st["LeaderId"] == 2 and st["Role"] == ROLE_FOLLOWER
    assert rig.sup is not None and rig.sup.counters["leader_changes"] == 1
    assert rig.sup.counters["leader_yields"] == 0


_FAST_SUCCESSION = {"leader_stale_s": 1.0, "leader_hold_s": 1.0, "leader_lost_s": 2.0,
                    "succession_grace_s": 1.0, "rejoin_confirm_s": 0.5}


def test_self_elected_leader_yields_when_the_old_leader_is_heard_again(
        rig_factory: Any, v3: FormationSpec) -> None:
    """A radio blackout: this aircraft (first successor) elects itself after leader_lost_s;
    when the old leader is heard again it follows it, in the flight plan's slot."""
    rig = rig_factory(formation=v3, timeouts=_FAST_SUCCESSION)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    flight.heard = set()
    flight.run(1.9)
    assert flight.status()["LeaderId"] == 0
    flight.run(0.6)  # the election at 2.1 s of silence, then a heartbeat (every 0.5 s)
    st = flight.status()
    assert st["LeaderId"] == 1 and st["Role"] == ROLE_LEADER
    flight.run(2.0)
    assert flight.status()["LeaderId"] == 1
    # blind to the others, it leads on its join layer (above or below the formation), so
    # the leaders of a split formation are stacked apart
    sup = rig.sup
    assert sup is not None and sup.my_name is not None
    slot = v3.slot_geometry(sup.my_name)
    assert abs(slot.join_layer) >= 10.0
    f = flight.last
    assert f is not None and f.in_control
    assert f.command["TargetAltitude"] == pytest.approx(ALT + slot.up + slot.join_layer,
                                                        abs=0.5)
    flight.heard = {0, 2}
    flight.run(0.3)  # fresh, not yet confirmed
    assert flight.status()["LeaderId"] == 1
    flight.run(1.0)
    st = flight.status()
    assert st["LeaderId"] == 0 and st["Role"] == ROLE_FOLLOWER
    sup = rig.sup
    assert sup is not None and sup.formation is v3  # the flight plan's formation, slots too
    assert sup.counters["leader_elections"] == 1 and sup.counters["leader_yields"] == 1
    assert sup._lead_hold is None and sup._lead_layer == 0.0
    f = flight.last
    assert f is not None and f.in_control
    assert_status(st, module=Module.FORMATION, mode=Mode.MAINTAIN)


def test_second_successor_waits_one_grace_then_follows_the_first(
        rig_factory: Any, v3: FormationSpec) -> None:
    """Aircraft 2 (second successor) does not elect itself at leader_lost_s: aircraft 1 is
    heard, so it follows aircraft 1 instead, in the slot derived from the flight plan."""
    rig = rig_factory(aircraft_id=2, formation=v3, timeouts=_FAST_SUCCESSION)
    leader = Aircraft(0.0, 200.0, 0.0)
    own = Aircraft(*slot_of(leader, cross=-SLOT_CROSS), 0.0)
    flight = Flight(rig, own, leader, {1: Aircraft(*slot_of(leader), 0.0)})
    flight.run(1.0)
    flight.heard = set()  # nobody heard: the blackout
    flight.run(2.5)  # past leader_lost_s, inside the grace
    assert flight.status()["LeaderId"] == 0
    flight.heard = {1}  # aircraft 1 heard again (leading, as it happens)
    flight.run(0.5)
    st = flight.status()
    assert st["LeaderId"] == 1 and st["Role"] == ROLE_FOLLOWER
    sup = rig.sup
    assert sup is not None and sup.formation is not None
    assert sup.formation.drone_by_id(0) is not None  # the old leader keeps a slot
    g = sup.formation.slot_geometry("3")
    assert (g.along, g.cross) == pytest.approx((0.0, -2 * SLOT_CROSS))
    assert sup.counters["leader_elections"] == 0


# ====================================================================== failsafes
def test_own_telemetry_stale_stops_commanding(rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3, timeouts={"telemetry_stale_s": 0.5})
    flight = in_formation_flight(rig)
    flight.run(1.0)
    assert flight.last is not None and flight.last.in_control
    flight.own_telemetry = False  # the autopilot's frames stop; the peers keep coming
    lost_at = rig.t - DT  # the last sample
    rows = flight.run(1.5)
    for t, f in rows:
        age = t - lost_at
        if age < 0.5 - 1e-9:
            assert f.in_control, f"t={t:.1f}: released before telemetry_stale_s"
        elif age > 0.5 + 1e-9:
            assert not f.in_control, f"t={t:.1f}: still commanding on {age:.1f} s old telemetry"
            assert f.command["HoldHeading"] == 0
    st = flight.status()
    assert st["SupState"] == int(SupState.FAILSAFE) and fault(st, "telemetry_stale")
    # telemetry back: commanding again
    flight.own_telemetry = True
    flight.run(0.6)
    assert flight.last is not None and flight.last.in_control
    assert not fault(flight.status(), "telemetry_stale")


LEADER_TIMEOUTS = {"leader_stale_s": 1.0, "leader_hold_s": 2.0, "loiter_s": 3.0,
                   "leader_lost_s": 60.0}


def test_leader_stale_holds_heading_then_loiters_then_returns_home(
        rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3, timeouts=LEADER_TIMEOUTS)
    # the formation flies course 10 deg, 1.5 km north of home
    flight = in_formation_flight(rig, course=10.0, north=1500.0, follow_commands=True)
    leader = flight.peers[0]
    leader.speed, leader.alt = 21.0, 310.0
    flight.run(1.0)
    assert flight.status()["ActiveModule"] == MODULE_CODES[Module.FORMATION]
    flight.heard.discard(0)  # the leader's broadcasts stop
    last_heard = rig.t - DT
    stale, hold, loiter = (LEADER_TIMEOUTS[k] for k in ("leader_stale_s", "leader_hold_s",
                                                         "loiter_s"))
    t_hold = last_heard + stale
    t_loiter = t_hold + hold
    t_home = t_loiter + loiter
    rows = flight.run(t_home - last_heard + 2.0)
    margin = DT + 1e-6

    def phase(lo: float, hi: float) -> list[tuple[float, Frames]]:
        return [(t, f) for t, f in rows if lo + margin < t < hi - margin]

    for t, f in phase(last_heard, t_hold):
        assert f.in_control, t
        if f.status is not None:  # still the formation until leader_stale_s
            assert f.status["ActiveModule"] == MODULE_CODES[Module.FORMATION], (t, f.status)
    held = phase(t_hold, t_loiter)
    assert held
    sup = rig.sup
    assert sup is not None and sup.my_name is not None
    slot = v3.slot_geometry(sup.my_name)
    assert abs(slot.join_layer) >= 10.0
    for t, f in held:
        # the leader's last heading and speed, exactly as it last broadcast them, at its
        # altitude plus the slot's height and the follower's join layer: blind to the
        # leader, the followers are stacked off its level
        assert f.in_control, t
        assert f.heading == pytest.approx(10.0, abs=0.02), (t, f.command)
        assert f.command["TargetAltitude"] == pytest.approx(310.0 + slot.up + slot.join_layer,
                                                            abs=0.2)
        assert f.command["TargetSpeed"] == pytest.approx(21.0, abs=0.02)
    loitering = phase(t_loiter, t_home)
    assert loitering
    headings = [f.heading for _, f in loitering]
    assert all(f.in_control for _, f in loitering)
    # circling: no longer the held heading, and turning one way all the time
    assert all(abs(angle_diff(h, 10.0)) > 1.0 for h in headings[1:]), headings
    turns = [angle_diff(b, a) for a, b in itertools.pairwise(headings)]
    # breaking away to the side of its slot (right of the leader): right turns all along
    assert all(d > 0 for d in turns), turns
    assert abs(sum(turns)) > 20.0, turns
    going_home = phase(t_home, math.inf)
    assert going_home
    for t, f in going_home[2:]:
        to_home = bearing_deg(-flight.own.x, -flight.own.y)
        assert abs(angle_diff(f.heading, to_home)) < 30.0, (t, f.heading, to_home)
    st = flight.status()
    assert_status(st, module=Module.FAILSAFE, mode=Mode.FAILSAFE, state=SupState.FAILSAFE)
    assert fault(st, "leader_stale")
    assert st["LeaderId"] == 0  # not yet lost: leader_lost_s is 60 s


def test_a_follower_s_failsafe_loiter_breaks_away_to_its_own_side(
        rig_factory: Any, v3: FormationSpec) -> None:
    """The failsafe loiter's circle lies beside the follower's track on its slot's side,
    the follower on its edge turning that way; a slot on the left turns left. (Circling its
    own position the configured way sent a left-hand follower across its neighbour.)"""
    for aircraft_id, side in ((1, 1), (2, -1)):  # drone "2" right of the leader, "3" left
        rig = rig_factory(aircraft_id=aircraft_id, formation=v3)
        sup = rig.sup
        assert sup is not None
        sup.leader_id = 0  # a follower of aircraft 0
        own = LocalState(100.0, 200.0, 300.0, 20.0, math.radians(90.0), 0.0, 0.0)  # east
        radius, configured = sup._loiter_spec()
        (cx, cy), direction = sup._break_away(own, radius, configured)
        assert direction == side
        lim = sup.config.limits
        flown = loiter_radius(radius, clamp_speed(lim.cruise_speed, lim), lim)
        # flying east, the right side is south: the centre one loiter radius that way
        assert (cx, cy) == pytest.approx((100.0, 200.0 - side * flown))
        sup.leader_id = aircraft_id  # a leader circles where it is, the configured way
        assert sup._break_away(own, radius, configured) == ((100.0, 200.0), configured)


def test_status_reports_each_failsafe_stage(rig_factory: Any, v3: FormationSpec) -> None:
    """The heartbeat during the stale-leader chain: failsafe module and state, fault bit."""
    rig = rig_factory(formation=v3, timeouts=LEADER_TIMEOUTS)
    flight = in_formation_flight(rig, follow_commands=True)
    flight.run(1.0)
    flight.heard.discard(0)
    seen = []
    for _, f in flight.run(8.0):
        if f.status is not None:
            seen.append((f.status["ActiveModule"], f.status["SupState"],
                         fault(f.status, "leader_stale")))
    codes = [s for s in seen if s[0] == MODULE_CODES[Module.FAILSAFE]]
    assert codes and all(state == int(SupState.FAILSAFE) and stale for _, state, stale in codes)
    assert seen[0][0] == MODULE_CODES[Module.FORMATION]


def test_a_rule_says_what_the_hold_holds(rig_factory: Any, v3: FormationSpec,
                                          tmp_path: Path) -> None:
    """The hold's targets come from the rule's decision (heading/altitude/speed), so a rule
    author can change what is held: here a site rule holds 90 deg at 350 m and 18 m/s."""
    import shutil

    rules = tmp_path / "rules"
    shutil.copytree(RULES_DIR, rules, ignore=shutil.ignore_patterns("tests"))
    (rules / "site.clp").write_text(
        "; override: hold-leader-heading\n"
        "(defrule hold-leader-heading\n"
        "  (logical (leader-failsafe (stage hold)))\n"
        "  =>\n"
        "  (assert (claim (priority 600) (source hold-leader-heading)\n"
        "    (module failsafe) (mode failsafe) (in-control TRUE) (action hold_heading)\n"
        "    (heading 1.5707963) (altitude 350.0) (speed 18.0)\n"
        "    (reason \"site rule: hold east\"))))\n")
    rig = rig_factory(formation=v3, timeouts=LEADER_TIMEOUTS, rules_dir=rules)
    flight = in_formation_flight(rig, course=10.0, north=1500.0, follow_commands=False)
    flight.run(1.0)
    flight.heard.discard(0)
    rows = flight.run(LEADER_TIMEOUTS["leader_stale_s"] + 0.5 * LEADER_TIMEOUTS["leader_hold_s"])
    held = [f for _, f in rows[-5:]]
    for f in held:
        assert f.in_control
        assert f.heading == pytest.approx(90.0, abs=0.02), f.command
        assert f.command["TargetAltitude"] == pytest.approx(350.0, abs=0.2)
        assert f.command["TargetSpeed"] == pytest.approx(18.0, abs=0.02)


def test_leader_returns_to_its_route_at_the_formation_turn_rate_after_avoidance(
        rig_factory: Any, v3: FormationSpec) -> None:
    """A formation leader flying its mission dodges a follower inside emergency space; when
    the threat is gone it turns back onto its route no faster than the formation's
    turn-rate limit, from the course it is flying (the route's paced heading went on
    turning meanwhile: resuming it would snap across the followers' slots)."""
    rig = rig_factory(aircraft_id=0, formation=v3, mission=_mission())
    intruder = Aircraft(3.0, 2.0)
    flight = Flight(rig, Aircraft(0.0, 0.0), None,
                    {1: intruder, 2: Aircraft(-SLOT_CROSS, SLOT_ALONG)}, follow_commands=True)
    # the module of every tick (the heartbeat, at 2 Hz, can miss a short escape)
    rows: list[tuple[float, Any]] = []
    modules: list[Module] = []

    def run(seconds: float) -> None:
        for _ in range(round(seconds / DT)):
            rows.append((rig.t, flight.step()))
            assert rig.sup is not None and rig.sup.last is not None
            modules.append(rig.sup.last.module)

    run(3.0)
    assert Module.COLLISION_AVOIDANCE in modules
    intruder.x, intruder.y = 400.0, -400.0  # gone
    run(25.0)
    limit = math.degrees(_turn_limit(v3)) * DT
    assert modules[-1] is Module.NAVIGATION
    assert [f.status["ActiveModule"] for _, f in rows if f.status is not None][-1] == \
        MODULE_CODES[Module.NAVIGATION]
    # every heading step once the avoidance has let go is within the formation's limit
    last_ca = max(i for i, m in enumerate(modules) if m is not Module.NAVIGATION)
    steps = [abs(angle_diff(b.heading, a.heading)) for (_, a), (_, b)
             in itertools.pairwise(rows[last_ca + 5:]) if a.in_control and b.in_control]
    assert max(steps) <= limit + 0.05, (max(steps), limit)


def test_link_degraded_while_a_formation_member_is_silent(
        rig_factory: Any, v3: FormationSpec) -> None:
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    assert not fault(flight.status(), "link_degraded")
    flight.heard.discard(2)  # aircraft 2's broadcasts stop; the leader is still heard
    stale = rig.config.timeouts.leader_stale_s
    flight.run(stale - 1.0)
    assert not fault(flight.status(), "link_degraded")
    flight.run(2.0)
    st = flight.status()
    assert fault(st, "link_degraded") and not fault(st, "leader_stale")
    flight.heard.add(2)
    flight.run(1.0)
    assert not fault(flight.status(), "link_degraded")


def test_rules_reload_failed_while_the_last_reload_was_rejected(
        rig_factory: Any, v3: FormationSpec, tmp_path: Path) -> None:
    rules = tmp_path / "rules"
    shutil.copytree(DATA / "rules", rules, ignore=shutil.ignore_patterns("tests"))
    rig = rig_factory(formation=v3, rules_dir=rules)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    assert not fault(flight.status(), "rules_reload_failed")
    good = (rules / "bookkeeping.clp").read_text()
    (rules / "bookkeeping.clp").write_text(good + "\n(defrule broken\n")
    assert rig.sup is not None and not rig.sup.engine.reload()
    flight.run(1.0)
    st = flight.status()
    assert fault(st, "rules_reload_failed")
    assert st["ActiveModule"] == MODULE_CODES[Module.FORMATION]  # the old rules still run
    (rules / "bookkeeping.clp").write_text(good)
    assert rig.sup.engine.reload()
    flight.run(1.0)
    assert not fault(flight.status(), "rules_reload_failed")


def test_bus_off_sets_its_fault_until_a_heartbeat_carried_it_and_the_bus_is_back(
        rig_factory: Any, v3: FormationSpec) -> None:
    """A bus-off error frame (CAN_ERR_BUSOFF) raises FaultBusOff in the next heartbeat, even
    when the controller restarts long before that heartbeat is due; it clears after."""
    rig = rig_factory(formation=v3)
    flight = in_formation_flight(rig)
    flight.run(1.0)
    assert not fault(flight.status(), "bus_off")
    assert rig.bus is not None
    rig.bus.send(can.Message(arbitration_id=0x40, data=bytes(8), is_error_frame=True))
    rig.bus.send(can.Message(arbitration_id=0x100, data=bytes(8), is_error_frame=True))
    frames = flight.run(0.6)  # at least one heartbeat (every 0.5 s)
    beats = [f.status for _, f in frames if f.status is not None]
    assert beats and fault(beats[0], "bus_off")
    flight.run(1.0)
    assert not fault(flight.status(), "bus_off")
    assert rig.io.counters["rx_error_bus_off"] == 1
