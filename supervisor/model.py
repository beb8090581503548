"""Typed values that flow between the supervisor's modules.

All values are SI: metres, metres per second, radians, seconds. Headings and courses are
true (clockwise from north), in ``[0, 2*pi)``. Positions in a local frame are East-North-Up
(ENU) metres around a reference point chosen by the state manager. Times are seconds on the
supervisor's own monotonic clock, always passed in by the caller (never read inside logic),
so the bench can run lock-step and deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum, StrEnum

TWO_PI = 2.0 * math.pi
G = 9.80665  # m/s^2, standard gravity


def wrap_2pi(angle: float) -> float:
    """Wrap an angle to ``[0, 2*pi)`` (a heading)."""
    a = angle % TWO_PI
    return 0.0 if a >= TWO_PI else a


def wrap_pi(angle: float) -> float:
    """Wrap an angle to ``[-pi, pi)`` (a heading difference)."""
    return (angle + math.pi) % TWO_PI - math.pi


class Mode(StrEnum):
    """The thesis's flight modes, plus the supervisor's own ones (Figure 8.3)."""

    UNATTENDED = "unattended"
    SYNCHRONIZATION = "synchronization"
    MAINTAIN = "maintain"
    COLLISION_AVOIDANCE = "collision_avoidance"
    NAVIGATION = "navigation"
    FAILSAFE = "failsafe"


class Module(StrEnum):
    """Which module's output reaches the autopilot."""

    NONE = "none"
    FORMATION = "formation"
    COLLISION_AVOIDANCE = "collision_avoidance"
    NAVIGATION = "navigation"
    BLEND = "blend"
    FAILSAFE = "failsafe"


class SupState(IntEnum):
    """The supervisor's own state, as sent in its heartbeat (``SUP_Status.SupState``)."""

    INIT = 0
    STANDBY = 1
    ACTIVE = 2
    FAILSAFE = 3
    AGENT_OFF = 4
    FAULT = 5


class Zone(StrEnum):
    """The thesis's coordination spheres around an aircraft (Figure 4.6)."""

    EMERGENCY = "emergency"
    PERSONAL = "personal"
    SYNCHRONIZATION = "synchronization"
    FAR = "far"


@dataclass(frozen=True, slots=True)
class GeoState:
    """An aircraft's state in geodetic terms, as telemetry or the radio reports it."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    ground_speed: float
    course: float
    vertical_speed: float
    t_valid: float


@dataclass(frozen=True, slots=True)
class LocalState:
    """An aircraft's kinematic state in the local ENU frame at time of validity ``t``.

    ``turn_rate`` (rad/s, positive clockwise seen from above, i.e. course increasing) is an
    estimate; 0 when unknown.
    """

    x: float
    y: float
    z: float
    ground_speed: float
    course: float
    vertical_speed: float
    t: float
    turn_rate: float = 0.0

    def is_finite(self) -> bool:
        """Whether every field is a finite number (a state fit to compute with)."""
        f = math.isfinite
        return (f(self.x) and f(self.y) and f(self.z) and f(self.ground_speed)
                and f(self.course) and f(self.vertical_speed) and f(self.t)
                and f(self.turn_rate))

    @property
    def ve(self) -> float:
        """East velocity (m/s)."""
        return self.ground_speed * math.sin(self.course)

    @property
    def vn(self) -> float:
        """North velocity (m/s)."""
        return self.ground_speed * math.cos(self.course)

    def predict(self, t: float) -> LocalState:
        """Project the state to time ``t`` with a constant turn-rate, constant-speed model.

        Used to dead-reckon a peer whose data is ``t - self.t`` seconds old. Straight-line
        motion when the turn rate is negligible.
        """
        dt = t - self.t
        if dt == 0.0:
            return self
        v, c, w = self.ground_speed, self.course, self.turn_rate
        if abs(w) < 1e-6:
            dx, dy = v * math.sin(c) * dt, v * math.cos(c) * dt
            c2 = c
        else:
            c2 = c + w * dt
            dx = v / w * (math.cos(c) - math.cos(c2))
            dy = v / w * (math.sin(c2) - math.sin(c))
        # what dataclasses.replace(x=, y=, z=, course=, t=) makes, without its field walk
        return type(self)(self.x + dx, self.y + dy, self.z + self.vertical_speed * dt,
                          v, wrap_2pi(c2), self.vertical_speed, t, w)


@dataclass(frozen=True, slots=True)
class AircraftLimits:
    """Performance limits of the airframe that every module must respect."""

    min_speed: float = 15.0
    cruise_speed: float = 20.0
    max_speed: float = 28.0
    max_bank: float = math.radians(35.0)
    max_climb_rate: float = 3.0
    max_sink_rate: float = 3.0

    def max_turn_rate(self, speed: float) -> float:
        """Coordinated-turn rate (rad/s) at ``speed`` and the maximum bank angle."""
        return G * math.tan(self.max_bank) / max(speed, 1.0)


#: What an autopilot can do when its supervisor's commands stop (``OffboardLoss.action``).
OFFBOARD_LOSS_ACTIONS = ("continue", "loiter", "own_plan")


@dataclass(frozen=True, slots=True)
class OffboardLoss:
    """What an aircraft's own autopilot does when its supervisor falls silent.

    The autopilot's command timeout (ArduPilot's ``GUID_TIMEOUT``, PX4's offboard loss
    ``COM_OF_LOSS_T``/``COM_OBL_RC_ACT``): ``timeout_s`` after the last command it stops
    flying the supervisor's targets and does ``action``: ``continue`` holds the last targets
    (straight on), ``loiter`` circles the point where it let go at ``loiter_radius`` (m),
    clockwise for ``loiter_direction`` +1 (ArduPilot's default) or counter-clockwise for -1,
    ``own_plan`` flies its own mission (which the other aircraft do not know). Written per
    drone in the formation file, so every aircraft of the fleet knows what a peer whose
    supervisor died is flying (``supervisor.avoidance.fallback``).
    """

    action: str = "continue"
    timeout_s: float = 1.0
    loiter_radius: float = 80.0
    loiter_direction: int = 1


@dataclass(frozen=True, slots=True)
class Proposal:
    """One module's suggestion for the autopilot targets, or ``None`` for "no opinion".

    ``urgency`` in ``[0, 1]`` lets the rule engine blend or prioritise; ``mode`` is the
    module's own view of the flight mode (e.g. formation's synchronization/maintain).
    """

    source: Module
    heading: float | None = None
    altitude: float | None = None
    speed: float | None = None
    urgency: float = 0.0
    mode: Mode | None = None
    reason: str = ""


@dataclass(frozen=True, slots=True)
class Command:
    """Targets for the autopilot, as encoded in ``SUP_Command``.

    A ``None`` target is not held by the supervisor (the autopilot keeps its own).
    ``in_control`` False releases the autopilot to fly its own plan.
    """

    heading: float | None
    altitude: float | None
    speed: float | None
    in_control: bool

    @classmethod
    def release(cls) -> Command:
        """The command that hands control back to the autopilot."""
        return cls(None, None, None, False)
