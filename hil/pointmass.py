"""A point-mass fixed-wing aircraft with a simple autopilot, and a formation scenario on it.

No JSBSim needed: the aircraft is a point with airspeed, heading, bank and climb rate, flown
by the autopilot the supervisor talks to (targets: true heading, altitude, speed):

* heading hold: desired turn rate ``wrap(heading_err)/tau_heading`` (capped at the bank
  limit), bank command ``atan(V*r/g)``, bank follows with a first-order lag ``tau_bank`` and
  a roll-rate limit; the turn rate is ``g*tan(bank)/V`` (coordinated turn);
* altitude hold: climb command ``(h_target - h)/tau_altitude`` within the climb and sink
  limits, reached with a first-order lag ``tau_climb``;
* speed hold: first-order lag ``tau_speed`` with an acceleration limit; targets are clamped
  to the aircraft's speed range;
* optional constant wind (east, north m/s): ground velocity = air velocity + wind.

:func:`simulate_formation` flies a scripted leader (straight, a turn, straight; optionally
climbing) and followers steered by a formation controller seeing the leader through a
delayed, sampled radio link; it measures every follower against the *true* leader. It is
lock-step and deterministic (time is passed in).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from supervisor.formation import make_controller
from supervisor.formation.base import slot_errors
from supervisor.formation.geometry import SlotGeometry
from supervisor.model import AircraftLimits, G, LocalState, Mode, wrap_2pi, wrap_pi

FT = 0.3048


def _lag(dt: float, tau: float) -> float:
    """Fraction of the gap a first-order lag closes in ``dt``."""
    return 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)


class PointMassAircraft:
    """A fixed-wing point mass and its autopilot (heading, altitude and speed hold)."""

    def __init__(self, state: LocalState, limits: AircraftLimits | None = None, *,
                 tau_speed: float = 2.0, tau_bank: float = 0.5, tau_heading: float = 1.0,
                 tau_altitude: float = 2.0, tau_climb: float = 0.5, max_accel: float = 2.0,
                 max_roll_rate: float = math.radians(60.0),
                 wind: tuple[float, float] = (0.0, 0.0)) -> None:
        self.limits = limits or AircraftLimits()
        self.tau_speed, self.tau_bank, self.tau_heading = tau_speed, tau_bank, tau_heading
        self.tau_altitude, self.tau_climb = tau_altitude, tau_climb
        self.max_accel, self.max_roll_rate = max_accel, max_roll_rate
        self.wind = wind
        self.t = state.t
        self.x, self.y, self.z = state.x, state.y, state.z
        ax, ay = state.ve - wind[0], state.vn - wind[1]
        self.airspeed = math.hypot(ax, ay)
        self.heading = wrap_2pi(math.atan2(ax, ay)) if self.airspeed > 0 else state.course
        self.bank = math.atan(self.airspeed * state.turn_rate / G)
        self.climb = state.vertical_speed
        self.target_heading, self.target_altitude = self.heading, self.z
        self.target_speed = min(max(self.airspeed, self.limits.min_speed), self.limits.max_speed)

    def set_targets(self, heading: float | None = None, altitude: float | None = None,
                    speed: float | None = None) -> None:
        """New autopilot targets; ``None`` keeps the previous one. Speed is clamped to range."""
        for name, v in (("heading", heading), ("altitude", altitude), ("speed", speed)):
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{name} target {v!r} is not finite")
        if heading is not None:
            self.target_heading = wrap_2pi(heading)
        if altitude is not None:
            self.target_altitude = altitude
        if speed is not None:
            self.target_speed = min(max(speed, self.limits.min_speed), self.limits.max_speed)

    @property
    def turn_rate(self) -> float:
        """Current turn rate (rad/s, positive clockwise)."""
        return G * math.tan(self.bank) / max(self.airspeed, 1.0)

    def step(self, dt: float) -> None:
        """Advance ``dt`` seconds."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt {dt!r} must be a positive finite number of seconds")
        lim = self.limits
        v = max(self.airspeed, 1.0)
        r_max = G * math.tan(lim.max_bank) / v
        r_cmd = min(max(wrap_pi(self.target_heading - self.heading) / self.tau_heading,
                        -r_max), r_max)
        bank_cmd = math.atan(v * r_cmd / G)
        d_bank = (bank_cmd - self.bank) * _lag(dt, self.tau_bank)
        d_bank = min(max(d_bank, -self.max_roll_rate * dt), self.max_roll_rate * dt)
        self.bank = min(max(self.bank + d_bank, -lim.max_bank), lim.max_bank)
        r = G * math.tan(self.bank) / v
        h_mid = self.heading + 0.5 * r * dt
        self.heading = wrap_2pi(self.heading + r * dt)

        dv = (self.target_speed - self.airspeed) * _lag(dt, self.tau_speed)
        self.airspeed += min(max(dv, -self.max_accel * dt), self.max_accel * dt)

        climb_cmd = min(max((self.target_altitude - self.z) / self.tau_altitude,
                            -lim.max_sink_rate), lim.max_climb_rate)
        self.climb += (climb_cmd - self.climb) * _lag(dt, self.tau_climb)

        self.x += (self.airspeed * math.sin(h_mid) + self.wind[0]) * dt
        self.y += (self.airspeed * math.cos(h_mid) + self.wind[1]) * dt
        self.z += self.climb * dt
        self.t += dt

    def state(self, t: float | None = None) -> LocalState:
        """The aircraft's state (ground speed and course over ground), stamped ``t``."""
        ve = self.airspeed * math.sin(self.heading) + self.wind[0]
        vn = self.airspeed * math.cos(self.heading) + self.wind[1]
        return LocalState(self.x, self.y, self.z, math.hypot(ve, vn),
                          wrap_2pi(math.atan2(ve, vn)), self.climb,
                          self.t if t is None else t, self.turn_rate)


# ----------------------------------------------------------------------------- scenario


def slot_position(leader: LocalState, slot: SlotGeometry) -> tuple[float, float, float]:
    """ENU position of ``slot`` around ``leader``."""
    s, c = math.sin(leader.course), math.cos(leader.course)
    return (leader.x + slot.along * s + slot.cross * c,
            leader.y + slot.along * c - slot.cross * s,
            leader.z + slot.up)


def v_formation(distance_band: float = 8.0) -> dict[str, SlotGeometry]:
    """A V of 3: two followers 30 m behind and 30 m either side, thesis factors +/-4."""
    d = math.hypot(30.0, 30.0)
    return {
        "right": SlotGeometry(-30.0, 30.0, 0.0, d - distance_band, d + distance_band, 4.0, d),
        "left": SlotGeometry(-30.0, -30.0, 0.0, d - distance_band, d + distance_band, -4.0, d),
    }


@dataclass(frozen=True, slots=True)
class Metrics:
    """Slot-error statistics of one follower over a time window (m, fractions)."""

    rms_along: float
    rms_cross: float
    rms_up: float
    rms_total: float
    max_total: float
    mode_fraction: dict[str, float]
    min_separation: float


@dataclass
class FormationRun:
    """Time series of one simulated formation flight (10 Hz control instants)."""

    algorithm: str
    delay: float
    times: list[float] = field(default_factory=list)
    errors: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    modes: dict[str, list[Mode | None]] = field(default_factory=dict)
    separation: dict[str, list[float]] = field(default_factory=dict)
    windows: dict[str, tuple[float, float]] = field(default_factory=dict)

    def metrics(self, follower: str, window: str = "all") -> Metrics:
        """Statistics of ``follower`` over a window: ``all``, ``before``, ``turn``, ``after``."""
        t0, t1 = self.windows[window]
        idx = [i for i, t in enumerate(self.times) if t0 <= t <= t1]
        if not idx:
            raise ValueError(f"window {window!r} ({t0}..{t1} s) holds no samples")
        err = [self.errors[follower][i] for i in idx]
        n = len(err)

        def rms(k: int) -> float:
            return math.sqrt(sum(e[k] ** 2 for e in err) / n)

        tot = [math.sqrt(a * a + c * c + u * u) for a, c, u in err]
        modes = [self.modes[follower][i] for i in idx]
        frac = {m.value: sum(1 for x in modes if x == m) / n
                for m in (Mode.UNATTENDED, Mode.SYNCHRONIZATION, Mode.MAINTAIN)}
        return Metrics(rms(0), rms(1), rms(2), math.sqrt(sum(x * x for x in tot) / n),
                       max(tot), frac, min(self.separation[follower][i] for i in idx))


def simulate_formation(algorithm: str, *, delay: float = 0.0, duration: float = 150.0,
                       turn_at: float = 60.0, turn_angle: float = math.radians(90.0),
                       leader_bank: float = math.radians(20.0), climb_rate: float = 0.0,
                       link_rate_hz: float = 5.0, control_rate_hz: float = 10.0,
                       physics_dt: float = 0.02, slots: dict[str, SlotGeometry] | None = None,
                       limits: AircraftLimits | None = None,
                       start_offsets: dict[str, tuple[float, float, float]] | None = None,
                       settle_s: float = 15.0, turn_window_s: float = 40.0,
                       params: dict[str, Any] | None = None) -> FormationRun:
    """Fly a leader and its followers; return the followers' slot errors against truth.

    The leader flies north at cruise speed, turns by ``turn_angle`` at ``turn_at`` banking at
    most ``leader_bank``, then flies straight; it climbs at ``climb_rate`` throughout. The
    radio samples the leader's true state at ``link_rate_hz`` (position, speed, course,
    vertical speed only: the turn rate is not broadcast) and delivers each sample ``delay``
    seconds later, stamped with its time of validity. Each follower starts at its slot
    (plus ``start_offsets``) and runs ``algorithm`` at ``control_rate_hz``. Windows:
    ``all`` from ``settle_s`` on, ``before`` from ``settle_s`` to ``turn_at``, ``turn`` from
    ``turn_at`` for ``turn_window_s`` (the turn and the recovery from it), ``after`` from
    then to the end (straight flight again).
    """
    limits = limits or AircraftLimits()
    slots = slots or v_formation()
    start_offsets = start_offsets or {}
    leader_limits = AircraftLimits(limits.min_speed, limits.cruise_speed, limits.max_speed,
                                   leader_bank, limits.max_climb_rate, limits.max_sink_rate)
    h0 = 100.0
    lead = PointMassAircraft(
        LocalState(0.0, 0.0, h0, limits.cruise_speed, 0.0, climb_rate, 0.0), leader_limits)
    lead0 = lead.state()
    followers: dict[str, PointMassAircraft] = {}
    for name, slot in slots.items():
        x, y, z = slot_position(lead0, slot)
        ox, oy, oz = start_offsets.get(name, (0.0, 0.0, 0.0))
        followers[name] = PointMassAircraft(
            LocalState(x + ox, y + oy, z + oz, limits.cruise_speed, 0.0, climb_rate, 0.0), limits)
    ctrls = {name: make_controller(algorithm, limits, **(params or {})) for name in slots}
    run = FormationRun(algorithm, delay)
    run.windows = {"all": (settle_s, duration), "before": (settle_s, turn_at),
                   "turn": (turn_at, turn_at + turn_window_s),
                   "after": (turn_at + turn_window_s, duration)}
    for name in slots:
        run.errors[name], run.modes[name], run.separation[name] = [], [], []

    in_flight: deque[tuple[float, LocalState]] = deque()
    received: LocalState | None = None
    n_steps = round(duration / physics_dt)
    link_every = max(1, round(1.0 / (link_rate_hz * physics_dt)))
    ctrl_every = max(1, round(1.0 / (control_rate_hz * physics_dt)))
    for k in range(n_steps + 1):
        t = k * physics_dt
        lead.set_targets(heading=turn_angle if t >= turn_at else 0.0,
                         altitude=h0 + climb_rate * t, speed=limits.cruise_speed)
        truth = lead.state(t)
        if k % link_every == 0:
            in_flight.append((t + delay, LocalState(truth.x, truth.y, truth.z,
                                                    truth.ground_speed, truth.course,
                                                    truth.vertical_speed, t)))
        while in_flight and in_flight[0][0] <= t + 1e-9:
            received = in_flight.popleft()[1]
        if k % ctrl_every == 0:
            run.times.append(t)
            states = {name: f.state(t) for name, f in followers.items()}
            for name, f in followers.items():
                own = states[name]
                out = ctrls[name].update(own, received, slots[name], t)
                p = out.proposal
                f.set_targets(p.heading, p.altitude, p.speed)
                run.errors[name].append(slot_errors(own, truth, slots[name]))
                run.modes[name].append(p.mode)
                others: Sequence[LocalState] = [truth] + [s for n, s in states.items()
                                                          if n != name]
                run.separation[name].append(min(
                    math.dist((own.x, own.y, own.z), (o.x, o.y, o.z)) for o in others))
        lead.step(physics_dt)
        for f in followers.values():
            f.step(physics_dt)
    return run
