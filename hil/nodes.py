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
from typing import Protocol

from supervisor.command import heading_deg
from supervisor.io.manager import IOManager
from supervisor.state import GPS_WEEK_MS

COMMAND_TIMEOUT_S = 1.0
MODE_GUIDED, MODE_MISSION = 4, 3


class Aircraft(Protocol):
    """What the autopilot node needs of a simulated aircraft (``hil.fdm.JSBSimAircraft``)."""

    def set_targets(self, heading_rad: float | None, altitude_m: float | None,
                    speed_mps: float | None) -> None: ...

    def state(self):  # -> AircraftTruth
        ...


@dataclass
class OwnPlan:
    """The autopilot's own route, flown when the supervisor is not in control: a list of
    (start time, heading, climb rate, speed) legs, from the scenario.

    ``turn_rate`` (rad/s) paces the change of heading between legs, as a leader's route is
    flown with turns its formation can follow (see
    ``supervisor.formation.turns.formation_turn_rate``); ``None`` steps the heading target
    at once and leaves the turn to the autopilot's bank limit.
    """

    legs: list[tuple[float, float, float, float]]
    start_alt: float
    turn_rate: float | None = None
    _starts: list[float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.turn_rate is not None and not (math.isfinite(self.turn_rate)
                                               and self.turn_rate > 0.0):
            raise ValueError(f"turn_rate {self.turn_rate!r} rad/s must be finite and > 0")
        # the heading each leg's turn starts from: where the previous turn got to
        self._starts = []
        h = self.legs[0][1] if self.legs else 0.0
        for i, (t0, target, _climb, _v) in enumerate(self.legs):
            self._starts.append(h)
            t1 = self.legs[i + 1][0] if i + 1 < len(self.legs) else math.inf
            h = self._heading_on(h, target, t1 - t0)

    def _heading_on(self, start: float, target: float, dt: float) -> float:
        if self.turn_rate is None:
            return target
        delta = math.remainder(target - start, 2.0 * math.pi)
        step = min(self.turn_rate * max(dt, 0.0), abs(delta))
        return (start + math.copysign(step, delta)) % (2.0 * math.pi)

    def targets(self, t: float) -> tuple[float, float, float]:
        alt = self.start_alt
        heading, speed = self.legs[0][1], self.legs[0][3]
        for i, (t0, h, climb, v) in enumerate(self.legs):
            if t < t0:
                break
            t1 = self.legs[i + 1][0] if i + 1 < len(self.legs) else math.inf
            alt += climb * (min(t, t1) - t0)
            heading, speed = self._heading_on(self._starts[i], h, t - t0), v
        return heading, alt, speed


class AutopilotNode:
    """Plays an aircraft's own autopilot on its CAN bus.

    Sends the four telemetry frames at 10 Hz with the GPS time of validity, applies the
    supervisor's ``SUP_Command`` targets while they are fresh and ``InControl`` is set, and
    otherwise flies its own plan (if it has one) or holds its last targets.
    """

    def __init__(self, aircraft: Aircraft, io: IOManager, *, gps_epoch_ms: int,
                 plan: OwnPlan | None = None, gps_noise: Callable[[], float] | None = None,
                 lat0: float = 45.0) -> None:
        self.aircraft = aircraft
        self.io = io
        self.gps_epoch_ms = gps_epoch_ms
        self.plan = plan
        self.gps_noise_m = 0.0
        self.rng = random.Random(0)
        self._cmd_seq = 0
        self._cmd_t = -math.inf
        self.in_control = False
        self.lat0 = lat0

    def apply_commands(self, now: float) -> None:
        """Take the supervisor's latest command, or fall back to the own plan."""
        cmd = self.io.latest("SUP_Command")
        if cmd is not None and cmd.seq != self._cmd_seq:
            self._cmd_seq = cmd.seq
            self._cmd_t = now
            v = cmd.values
            self.in_control = bool(v["InControl"])
            if self.in_control:
                self.aircraft.set_targets(
                    math.radians(v["TargetHeading"]) if v["HoldHeading"] else None,
                    v["TargetAltitude"] if v["HoldAltitude"] else None,
                    v["TargetSpeed"] if v["HoldSpeed"] else None)
        if now - self._cmd_t > COMMAND_TIMEOUT_S:
            self.in_control = False
        if not self.in_control and self.plan is not None:
            h, a, s = self.plan.targets(now)
            self.aircraft.set_targets(h, a, s)

    def send_telemetry(self, now: float) -> None:
        """Send one telemetry sample (position, kinematics, attitude, then status)."""
        s = self.aircraft.state()
        lat, lon = s.lat_deg, s.lon_deg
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
            "GpsFix": 3, "Armed": 1,
            "BatteryPercent": round(s.battery_percent), "BatteryVoltage": 16.0})


@dataclass(order=True)
class _Pending:
    due: float
    order: int
    dest: int = field(compare=False)
    source: int = field(compare=False)
    position: dict[str, float] = field(compare=False)
    motion: dict[str, float] = field(compare=False)


class RadioLink:
    """The thesis's router R: forwards each aircraft's own-state broadcast to the others.

    Every new ``SUP_OwnPosition``/``SUP_OwnMotion`` pair on aircraft ``i``'s bus is delivered
    to every other bus as ``RADIO_PeerPosition<i>``/``RADIO_PeerMotion<i>`` after
    ``latency + U(0, jitter)`` seconds, unless lost (probability ``loss``), out of range, or
    inside a blackout, or its sender was cut off (leader lost).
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
        self.silenced: dict[int, float] = {}  # aircraft id -> from time
        self._seen: dict[int, int] = {}
        self._queue: list[_Pending] = []
        self._order = 0
        self.stats = {"sent": 0, "delivered": 0, "lost": 0, "out_of_range": 0, "blackout": 0}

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
            if src in self.silenced and now >= self.silenced[src]:
                continue
            self.stats["sent"] += 1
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
                heapq.heappush(self._queue, _Pending(due, self._order, dest, src,
                                                     dict(pos.values), dict(mot.values)))
        while self._queue and self._queue[0].due <= now + 1e-9:
            p = heapq.heappop(self._queue)
            if self._blacked_out(p.due):
                self.stats["blackout"] += 1
                continue
            io = self.nodes[p.dest]
            pos_name, mot_name = io.contract.peer_frame_names(p.source)
            io.send(pos_name, p.position)
            io.send(mot_name, p.motion)
            self.stats["delivered"] += 1
