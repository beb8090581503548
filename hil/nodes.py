"""The bench's CAN nodes: each aircraft's autopilot, and the radio link between aircraft.

Both talk CAN through the same ``IOManager`` and contract as the supervisor, so frames on
the bench are exactly the frames on an aircraft. Time is the bench's simulated clock.
"""

from __future__ import annotations

import heapq
import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import can

from hil.gps import GpsError
from supervisor.command import heading_deg
from supervisor.errors import ContractError
from supervisor.io.manager import IOManager
from supervisor.state import GPS_WEEK_MS

COMMAND_TIMEOUT_S = 1.0
"""Default age (s) after which the supervisor's last command is stale (``[autopilot]``)."""
MODE_GUIDED, MODE_MISSION = 4, 3
ON_TIMEOUT = ("continue", "loiter", "own_plan")
LOITER_LEAD_S = 1.0
"""How far (s) the loiter's heading target leads the circle's tangent (heading-hold lag)."""


class Aircraft(Protocol):
    """What the autopilot node needs of a simulated aircraft (``hil.fdm.JSBSimAircraft``)."""

    def set_targets(self, heading_rad: float | None, altitude_m: float | None,
                    speed_mps: float | None) -> None: ...

    def state(self):  # -> AircraftTruth
        ...


@dataclass(frozen=True, slots=True)
class PlanLeg:
    """One leg of an own plan, from ``t0`` (s): fly ``heading`` (rad, true), reached by
    ``turn`` (``"left"``/``"right"``/None: the shortest way) or by ``turn_by`` (signed rad,
    + right, any size, from the previous leg's heading); climb at ``climb_rate`` (m/s) or go
    to ``altitude`` (m above the plan's start altitude; the autopilot climbs at its limit);
    at ``speed`` (m/s). ``turn_rate`` (rad/s) paces the turn onto the leg (None: the plan's
    rate)."""

    t0: float
    heading: float
    climb_rate: float
    speed: float
    altitude: float | None = None
    turn: str | None = None
    turn_by: float | None = None
    turn_rate: float | None = None


def _move(start: float, target: float, rate: float | None, dt: float) -> float:
    """From ``start`` toward ``target`` at ``rate`` per s for ``dt`` s (None: at once)."""
    if rate is None:
        return target
    step = min(rate * max(dt, 0.0), abs(target - start))
    return start + math.copysign(step, target - start)


@dataclass
class OwnPlan:
    """The autopilot's own route, flown when the supervisor is not in control: legs from
    the scenario (:class:`PlanLeg`, or ``(start time, heading, climb rate, speed)`` tuples).

    ``turn_rate`` (rad/s) paces the change of heading between legs, as a leader's route is
    flown with turns its formation can follow (see
    ``supervisor.formation.turns.formation_turn_rate``); a leg's own ``turn_rate`` wins
    (each leg turns at its own speed's limit); ``None`` steps the heading target at once and
    leaves the turn to the autopilot's bank limit (the short way). Headings are followed
    unwrapped, so a leg may turn 270 deg right or a full circle left. ``start_heading``
    (rad; default: the first leg's) is where the first turn starts.
    """

    legs: list[Any]
    start_alt: float
    turn_rate: float | None = None
    start_heading: float | None = None
    _legs: list[PlanLeg] = field(init=False, repr=False)
    _starts: list[tuple[float, float, float]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.turn_rate is not None and not (math.isfinite(self.turn_rate)
                                               and self.turn_rate > 0.0):
            raise ValueError(f"turn_rate {self.turn_rate!r} rad/s must be finite and > 0")
        self._legs = [x if isinstance(x, PlanLeg) else PlanLeg(*x) for x in self.legs]
        for leg in self._legs:
            if leg.turn_rate is not None and not (math.isfinite(leg.turn_rate)
                                                  and leg.turn_rate > 0.0):
                raise ValueError(f"leg turn_rate {leg.turn_rate!r} rad/s must be finite "
                                 "and > 0")
        # per leg: (unwrapped heading the turn starts from, unwrapped target, start altitude)
        self._starts = []
        h0 = self.start_heading if self.start_heading is not None else (
            self._legs[0].heading if self._legs else 0.0)
        reached = target = h0
        alt = self.start_alt
        for i, leg in enumerate(self._legs):
            if leg.turn_by is not None:
                target = target + leg.turn_by
            else:
                d = math.remainder(leg.heading - target, 2.0 * math.pi)
                if leg.turn == "right" and d < 0.0:
                    d += 2.0 * math.pi
                elif leg.turn == "left" and d > 0.0:
                    d -= 2.0 * math.pi
                target = target + d
            self._starts.append((reached, target, alt))
            t1 = self._legs[i + 1].t0 if i + 1 < len(self._legs) else math.inf
            reached = _move(reached, target, self._rate(leg), t1 - leg.t0)
            alt = (self.start_alt + leg.altitude if leg.altitude is not None
                   else alt + leg.climb_rate * (t1 - leg.t0))

    def _rate(self, leg: PlanLeg) -> float | None:
        return leg.turn_rate if leg.turn_rate is not None else self.turn_rate

    def _index(self, t: float) -> int:
        i = 0
        for k, leg in enumerate(self._legs):
            if t >= leg.t0:
                i = k
        return i

    def leg_turns(self) -> list[tuple[float, float, float, float | None, float]]:
        """Per leg: (start time, unwrapped heading its turn starts from, unwrapped heading
        it turns to, its turn rate or None when unpaced, its speed): what the plan's
        announcer (``hil.announce``) tells of it."""
        return [(leg.t0, start, target, self._rate(leg), leg.speed)
                for leg, (start, target, _) in zip(self._legs, self._starts, strict=True)]

    def turn_rate_at(self, t: float) -> float | None:
        """The turn rate (rad/s) of the leg flown at ``t`` (None: unpaced)."""
        return self._rate(self._legs[self._index(t)]) if self._legs else self.turn_rate

    def targets(self, t: float) -> tuple[float, float, float]:
        """(heading rad in [0, 2 pi), altitude m, speed m/s) the plan flies at ``t``."""
        if not self._legs:
            return (self.start_heading or 0.0), self.start_alt, 0.0
        i = self._index(t)
        leg = self._legs[i]
        start, target, alt0 = self._starts[i]
        if t < leg.t0:  # before the plan starts
            return start % (2.0 * math.pi), alt0, leg.speed
        heading = _move(start, target, self._rate(leg), t - leg.t0)
        alt = (self.start_alt + leg.altitude if leg.altitude is not None
               else alt0 + leg.climb_rate * (t - leg.t0))
        return heading % (2.0 * math.pi), alt, leg.speed


class AutopilotNode:
    """Plays an aircraft's own autopilot on its CAN bus.

    Sends the four telemetry frames at 10 Hz with the GPS time of validity, and applies the
    supervisor's ``SUP_Command`` targets while they are fresh and ``InControl`` is set.
    Until the supervisor first takes control it flies its own plan (if it has one). When
    the supervisor lets go (``InControl`` cleared, or no new command for
    ``command_timeout_s``: ArduPilot's GUID_TIMEOUT, PX4's offboard loss) it does
    ``on_timeout``: ``continue`` holds the last targets; ``loiter`` circles the point where
    it let go, right-hand, at radius ``loiter_radius_m``, at that altitude and
    ``cruise_speed``; ``own_plan`` flies its plan, its heading target slewed from the
    heading it has at take-over to the plan's at the plan's turn rate (no snap across a
    follower's path at the bank limit).
    """

    def __init__(self, aircraft: Aircraft, io: IOManager, *, gps_epoch_ms: int,
                 plan: OwnPlan | None = None, gps_noise: Callable[[], float] | None = None,
                 lat0: float = 45.0, command_timeout_s: float = COMMAND_TIMEOUT_S,
                 on_timeout: str = "own_plan", loiter_radius_m: float = 150.0,
                 cruise_speed: float = 20.0, noise_seed: int | str = 0) -> None:
        if on_timeout not in ON_TIMEOUT:
            raise ValueError(f"on_timeout {on_timeout!r} is not one of {', '.join(ON_TIMEOUT)}")
        self.aircraft = aircraft
        self.io = io
        self.gps_epoch_ms = gps_epoch_ms
        self.plan = plan
        self.gps_noise_m = 0.0
        self.gps_errors: list[GpsError] = []
        #: the GPS noise's own generator: seed it per aircraft (the bench: from the
        #: scenario's seed and the aircraft id), or every aircraft gets the same noise
        self.rng = random.Random(noise_seed)
        #: faults on what the autopilot reports (set by the bench from the scenario)
        self.gps_fix_lost = False
        self.battery_drained = 0.0  # percent below the flight model's
        self._cmd_seq = 0
        self._cmd_t = -math.inf
        self.in_control = False
        self.lat0 = lat0
        self.command_timeout_s = command_timeout_s
        self.on_timeout = on_timeout
        self.loiter_radius_m = loiter_radius_m
        self.cruise_speed = cruise_speed
        self.fallback: str | None = None  # what the autopilot flies after a take-over
        self._had_control = False
        self._loiter: tuple[float, float, float] | None = None  # lat, lon, alt
        self._slew: tuple[float, float] | None = None  # heading, time at take-over

    def apply_commands(self, now: float) -> None:
        """Take the supervisor's latest command, or fall back (see the class)."""
        cmd = self.io.latest("SUP_Command")
        was = self.in_control
        if cmd is not None and cmd.seq != self._cmd_seq:
            self._cmd_seq = cmd.seq
            self._cmd_t = now
            v = cmd.values
            self.in_control = bool(v["InControl"])
            if self.in_control:
                self._had_control = True
                self.fallback = None
                self.aircraft.set_targets(
                    math.radians(v["TargetHeading"]) if v["HoldHeading"] else None,
                    v["TargetAltitude"] if v["HoldAltitude"] else None,
                    v["TargetSpeed"] if v["HoldSpeed"] else None)
        if now - self._cmd_t > self.command_timeout_s:
            self.in_control = False
        if was and not self.in_control:
            self._take_over(now)
        if not self.in_control:
            self._fly_own(now)

    @property
    def flies_plan(self) -> bool:
        """Whether the autopilot flies its own plan as planned: not under the supervisor's
        command, not loitering, not slewing back to the plan after a take-over."""
        if self.in_control or self.plan is None or self._slew is not None:
            return False
        return not self._had_control or self.fallback == "own_plan"

    def _take_over(self, now: float) -> None:
        """The supervisor let go at ``now``: start ``on_timeout``."""
        self.fallback = self.on_timeout
        s = self.aircraft.state()
        if self.on_timeout == "loiter":
            self._loiter = (s.lat_deg, s.lon_deg, s.alt_m)
        elif self.on_timeout == "own_plan":
            self._slew = (s.heading, now)

    def _fly_own(self, now: float) -> None:
        mode = self.fallback if self._had_control else "own_plan"
        if mode == "loiter" and self._loiter is not None:
            self.aircraft.set_targets(self._loiter_heading(), self._loiter[2],
                                      self.cruise_speed)
        elif mode == "own_plan" and self.plan is not None:
            h, a, v = self.plan.targets(now)
            if self._slew is not None:
                h = self._slewed(h, now)
            self.aircraft.set_targets(h, a, v)

    def _slewed(self, plan_heading: float, now: float) -> float:
        """The heading target on the way from the take-over heading to the plan's."""
        assert self._slew is not None
        h0, t0 = self._slew
        rate = self.plan.turn_rate_at(now) if self.plan is not None else None
        if rate is None:
            self._slew = None
            return plan_heading
        d = math.remainder(plan_heading - h0, 2.0 * math.pi)
        reach = rate * (now - t0)
        if abs(d) <= reach:
            self._slew = None
            return plan_heading
        return (h0 + math.copysign(reach, d)) % (2.0 * math.pi)

    def _loiter_heading(self) -> float:
        """Right-hand circle about the loiter point: the clockwise tangent, turned in or out
        by the radial error (a vector field that converges on the circle)."""
        assert self._loiter is not None
        s = self.aircraft.state()
        north = (s.lat_deg - self._loiter[0]) * 111_320.0
        east = (s.lon_deg - self._loiter[1]) * 111_320.0 * math.cos(math.radians(self.lat0))
        d = math.hypot(north, east)
        r = self.loiter_radius_m
        bearing = math.atan2(east, north) if d > 1.0 else s.course - 0.5 * math.pi
        # lead the tangent by the circle's turn over LOITER_LEAD_S: a heading hold lags
        lead = self.cruise_speed / r * LOITER_LEAD_S
        return (bearing + 0.5 * math.pi + math.atan(2.0 * (d - r) / r)
                + lead) % (2.0 * math.pi)

    def send_telemetry(self, now: float) -> None:
        """Send one telemetry sample (position, kinematics, attitude, then status)."""
        s = self.aircraft.state()
        lat, lon = s.lat_deg, s.lon_deg
        for err in self.gps_errors:
            dn, de = err.offset(now)
            lat += dn / 111_320.0
            lon += de / (111_320.0 * math.cos(math.radians(self.lat0)))
        if self.gps_noise_m > 0.0:
            lat += self.rng.gauss(0.0, self.gps_noise_m) / 111_320.0
            lon += self.rng.gauss(0.0, self.gps_noise_m) / (111_320.0 * math.cos(
                math.radians(self.lat0)))
        c = self.io.contract

        def send(name: str, values: dict[str, float]) -> None:
            self.io.send(name, c.clamp(name, values))

        send("AP_Position", {"Latitude": lat, "Longitude": lon})
        send("AP_Kinematics", {
            "Altitude": s.alt_m, "GroundSpeed": s.ground_speed,
            "Course": heading_deg(s.course), "VerticalSpeed": s.vertical_speed})
        send("AP_Attitude", {
            "Roll": math.degrees(s.roll), "Pitch": math.degrees(s.pitch),
            "TrueHeading": heading_deg(s.heading), "Airspeed": s.airspeed})
        send("AP_Status", {
            "GpsTimeOfWeek": int(self.gps_epoch_ms + now * 1000.0) % GPS_WEEK_MS,
            "AutopilotMode": MODE_GUIDED if self.in_control else MODE_MISSION,
            "GpsFix": 0 if self.gps_fix_lost else 3, "Armed": 1,
            "BatteryPercent": round(max(0.0, s.battery_percent - self.battery_drained)),
            "BatteryVoltage": 16.0})


@dataclass(order=True)
class _Pending:
    due: float
    order: int
    dest: int = field(compare=False)
    source: int = field(compare=False)
    position: dict[str, float] = field(compare=False)
    motion: dict[str, float] = field(compare=False)
    intent: dict[str, float] | None = field(compare=False, default=None)
    config: dict[str, float] | None = field(compare=False, default=None)
    #: the position and motion frames encoded once for every destination of one broadcast
    #: (one dict shared by them), by the DBC of the destination's contract: None when they
    #: cannot be encoded (each destination's ``send`` then counts and logs the failure)
    frames: dict[object, tuple[can.Message, can.Message] | None] = field(
        compare=False, default_factory=dict)


class RadioLink:
    """The thesis's router R: forwards each aircraft's own-state broadcast to the others.

    Every new ``SUP_OwnPosition``/``SUP_OwnMotion`` pair on aircraft ``i``'s bus is delivered
    to every other bus as ``RADIO_PeerPosition<i>``/``RADIO_PeerMotion<i>`` (with its
    ``SUP_OwnIntent`` of the same time of validity, if one was sent, as
    ``RADIO_PeerIntent<i>``, protected again by the radio; and a new ``SUP_OwnConfig``, sent
    once a second, with the next state as ``RADIO_PeerConfig<i>``) after
    ``latency + U(0, jitter)`` seconds, unless lost (probability ``loss``), out of range, or
    inside a blackout, or its sender was cut off (leader lost: ``silenced`` holds, per
    aircraft, the intervals ``[from, until)`` its radio is silent; several are allowed).
    """

    def __init__(self, nodes: dict[int, IOManager], *, latency_s: float, jitter_s: float,
                 loss: float, range_m: float, seed: int) -> None:
        self.nodes = nodes
        self.latency_s = latency_s
        self.jitter_s = jitter_s
        self.loss = loss
        self.range_m = range_m
        self.rng = random.Random(seed)
        self.blackouts: list[tuple[float, float]] = []
        self.silenced: dict[int, list[tuple[float, float]]] = {}  # id -> [(from, until)]
        self._seen: dict[int, int] = {}
        self._seen_intent: dict[int, int] = {}
        self._seen_config: dict[int, int] = {}
        self._queue: list[tuple[float, int, _Pending]] = []
        self._order = 0
        # each source's RADIO_ frame names (position, motion, intent, config)
        self._names: dict[int, tuple[str, str, str, str]] = {}
        self.stats = {"sent": 0, "delivered": 0, "lost": 0, "out_of_range": 0, "blackout": 0}

    def silence(self, aircraft_id: int, start: float, until: float = math.inf) -> None:
        """Silence ``aircraft_id``'s radio in ``[start, until)``."""
        self.silenced.setdefault(aircraft_id, []).append((start, until))

    def is_silenced(self, aircraft_id: int, now: float) -> bool:
        """Whether ``aircraft_id``'s radio is silent at ``now``."""
        return any(a <= now < b for a, b in self.silenced.get(aircraft_id, ()))

    def _blacked_out(self, now: float) -> bool:
        return any(a <= now < b for a, b in self.blackouts)

    def step(self, now: float, positions: dict[int, tuple[float, float, float]]) -> None:
        """Pick up new broadcasts and deliver those that are due at ``now``."""
        for src, io in self.nodes.items():
            io.poll()
            mot = io.latest("SUP_OwnMotion")
            pos = io.latest("SUP_OwnPosition")
            if mot is None or pos is None or mot.seq == self._seen.get(src):
                continue
            self._seen[src] = mot.seq
            if self.is_silenced(src, now):
                continue
            intent = io.latest("SUP_OwnIntent")
            if intent is not None and (intent.seq == self._seen_intent.get(src) or int(
                    intent.values["TimeOfValidity"]) != int(mot.values["TimeOfValidity"])):
                intent = None
            if intent is not None:
                self._seen_intent[src] = intent.seq
            # the configuration rides with the next state: the same loss, latency and range
            config = io.latest("SUP_OwnConfig")
            if config is not None and config.seq == self._seen_config.get(src):
                config = None
            if config is not None:
                self._seen_config[src] = config.seq
            self.stats["sent"] += 1
            # one copy of each payload for every destination: nobody mutates a pending one
            position, motion = dict(pos.values), dict(mot.values)
            intent_values = _payload(intent.values) if intent is not None else None
            config_values = _payload(config.values) if config is not None else None
            frames: dict[object, tuple[can.Message, can.Message] | None] = {}
            for dest in self.nodes:
                if dest == src:
                    continue
                if self.loss > 0 and self.rng.random() < self.loss:
                    self.stats["lost"] += 1
                    continue
                a, b = positions.get(src), positions.get(dest)
                if a and b and math.dist(a, b) > self.range_m:
                    self.stats["out_of_range"] += 1
                    continue
                due = now + self.latency_s + (self.rng.uniform(0, self.jitter_s)
                                              if self.jitter_s else 0.0)
                self._order += 1
                # heaped as (due, order, pending): the order _Pending's own (due, order)
                # comparison gives (order is unique), compared as tuples in C
                heapq.heappush(self._queue, (due, self._order, _Pending(
                    due, self._order, dest, src, position, motion, intent_values,
                    config_values, frames)))
        queue = self._queue
        while queue and queue[0][0] <= now + 1e-9:
            p = heapq.heappop(queue)[2]
            if self._blacked_out(p.due):
                self.stats["blackout"] += 1
                continue
            io = self.nodes[p.dest]
            names = self._names.get(p.source)
            if names is None:
                names = self._names[p.source] = (
                    *io.contract.peer_frame_names(p.source),
                    f"RADIO_PeerIntent{p.source:02d}", f"RADIO_PeerConfig{p.source:02d}")
            shared = _shared_frames(io, p, names[0], names[1])
            if shared is None:
                io.send(names[0], p.position)
                io.send(names[1], p.motion)
            else:
                io.send_message(names[0], shared[0])
                io.send_message(names[1], shared[1])
            if p.intent is not None:
                io.send(names[2], p.intent)
            if p.config is not None:
                io.send(names[3], p.config)
            self.stats["delivered"] += 1


def _shared_frames(io: IOManager, p: _Pending, position: str, motion: str
                   ) -> tuple[can.Message, can.Message] | None:
    """The broadcast's ``position`` and ``motion`` frames as ``io``'s contract encodes them,
    encoded for the first destination and shared by the others on the same DBC (bytes the
    same: neither frame is protected, so no bus's counter is in them). Frames on the bench
    bus are delivered by reference and never mutated, so one message serves every bus."""
    contract = io.contract
    key = contract.db
    if key in p.frames:
        return p.frames[key]
    shared: tuple[can.Message, can.Message] | None = None
    try:
        ids = (contract.frame_id(position), contract.frame_id(motion))
        if not any(contract.specs[i].protected for i in ids):
            (pid, pdata), (mid, mdata) = (contract.encode(position, p.position),
                                          contract.encode(motion, p.motion))
            shared = (can.Message(arbitration_id=pid, data=pdata, is_extended_id=False),
                      can.Message(arbitration_id=mid, data=mdata, is_extended_id=False))
    except ContractError:
        shared = None
    p.frames[key] = shared
    return shared


def _payload(values: dict[str, float]) -> dict[str, float]:
    """A protected frame's signals without its CRC and counter (the radio protects again)."""
    return {k: v for k, v in values.items() if k not in ("CRC", "AliveCounter")}
