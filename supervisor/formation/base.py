"""The formation flight module's one interface, shared by every formation algorithm.

A :class:`FormationController` turns "where I am", "where the leader was (and when)" and
"where my slot is" into a :class:`~supervisor.model.Proposal` for the rule engine, plus the
numbers the rest of the supervisor needs to judge it: the slot error, how old the leader's
data is, whether it is stale, and the extra safety margin that age calls for. Algorithms are
named backends (``thesis``, ``predictive``) chosen in configuration through
:func:`supervisor.formation.make_controller`, in the manner of python-can's interfaces.

Time is always passed in: ``now`` is the supervisor's clock, and the leader's
``LocalState.t`` is its time of validity on the same clock (from GPS time), which may be
seconds behind ``now`` when the radio link is slow.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import MISSING, dataclass, fields
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from supervisor.errors import ConfigError
from supervisor.formation.geometry import SlotGeometry
from supervisor.model import AircraftLimits, LocalState, Mode, Module, Proposal
from supervisor.wind import Wind

if TYPE_CHECKING:
    from supervisor.formation.intent import AnnouncedPath

NAN = math.nan


@dataclass(frozen=True, slots=True)
class FormationOutput:
    """What a formation controller decided, and the state it based it on.

    Slot errors are metres, follower minus slot, in the leader's frame (``along`` positive
    ahead, ``cross`` positive right, ``up`` positive above), measured against the leader as
    this controller believes it is *now* (the ``thesis`` algorithm believes the last report;
    ``predictive`` dead-reckons it). They are ``nan`` when there is no usable leader.
    ``leader_age`` is ``now`` minus the leader's time of validity (``nan`` without one).
    ``leader_stale`` says the data is too old to fly close formation on; ``margin`` (m) is the
    extra safety distance that the data's age calls for (collision avoidance may add it to
    the personal and emergency space). ``speed_limited`` says the speed the slot needs is
    outside what the airframe can fly over the ground on that course in the current wind
    (the proposal flies the nearest feasible one).
    """

    proposal: Proposal
    slot_error_along: float
    slot_error_cross: float
    slot_error_up: float
    leader_age: float
    leader_stale: bool
    margin: float
    speed_limited: bool = False

    @property
    def slot_error(self) -> float:
        """Distance from the slot (m), ``nan`` when unknown."""
        return math.sqrt(
            self.slot_error_along**2 + self.slot_error_cross**2 + self.slot_error_up**2
        )

    @property
    def has_targets(self) -> bool:
        """True when the proposal holds at least one target."""
        p = self.proposal
        return p.heading is not None or p.altitude is not None or p.speed is not None


class FormationController(ABC):
    """One formation algorithm: leader + own state + slot -> proposal.

    Controllers keep a little memory (the leader's previous report, filters, the mode with
    its hysteresis), so one instance serves one follower; :meth:`reset` forgets it all.
    ``update`` never raises on bad input (``None`` leader, non-finite numbers, time going
    backwards): it answers with a proposal without targets and says why in ``reason``.
    """

    name: ClassVar[str]
    #: whether the algorithm uses a leader's announced intent (``set_intent``); the thesis
    #: baseline does not, and with it the supervisor uses no intent at all
    uses_intent: ClassVar[bool] = False

    def __init__(self, limits: AircraftLimits) -> None:
        validate_limits(limits)
        self.limits = limits

    @property
    def flies_in_air_mass(self) -> bool:
        """Whether the proposals' ground velocity carries the gust this aircraft meets (the
        leader dead-reckoned with it): the supervisor then flies them through the recent
        wind, gust included, not the mean (``Supervisor._air_command``)."""
        return False

    def set_intent(self, path: AnnouncedPath | None) -> None:  # noqa: B027 (optional hook)
        """The leader's announced path (:mod:`supervisor.formation.intent`) for the next
        ``update``, None when none is believed; ignored by algorithms that use none."""

    @property
    def flies_join_layers(self) -> bool:
        """Whether a follower away from its slot flies its join layer
        (:mod:`supervisor.formation.joinlayer`); the supervisor then also puts an aircraft
        that takes the lead blind (a succession) on its layer."""
        return False

    def set_altitude_band(self, low: float | None, high: float | None  # noqa: B027
                          ) -> None:
        """Altitudes (local ``z``, m; None: no limit) a join layer must stay within: the
        geofence's floor and ceiling, the avoidance's ``min_altitude``. They limit only the
        layer, never the slot's own height; ignored by algorithms that fly no layers."""

    @abstractmethod
    def update(self, own: LocalState, leader: LocalState | None, slot: SlotGeometry,
               now: float, *, wind: Wind | None = None) -> FormationOutput:
        """Compute the proposal for ``now`` from own state, leader report and slot.

        Proposals are a ground course and a ground speed; ``wind`` (the supervisor's
        estimate) sets the ground speeds the airframe can fly on that course
        (:func:`supervisor.wind.ground_speed_bounds`): without it, the airspeed range."""

    def leader_estimate(self, now: float) -> LocalState | None:
        """The controller's own estimate of the leader at ``now`` (dead-reckoned with its
        filtered turn rate), for collision avoidance to use instead of its straight-line
        projection; None if the controller keeps none (the thesis algorithm) or has no
        usable leader data."""
        return None

    @abstractmethod
    def reset(self) -> None:
        """Forget everything learnt from earlier updates (leader history, filters, mode)."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"


# --------------------------------------------------------------------------- helpers


def slot_is_finite(slot: SlotGeometry) -> bool:
    """True when every number of ``slot`` is finite."""
    return all(
        math.isfinite(v)
        for v in (slot.along, slot.cross, slot.up, slot.distance_min, slot.distance_max,
                  slot.steering_factor, slot.desired_distance, slot.join_layer,
                  slot.join_merge)
    )


def leader_frame(course: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """Unit vectors (east, north) ahead of and to the right of a course."""
    s, c = math.sin(course), math.cos(course)
    return (s, c), (c, -s)


def slot_errors(own: LocalState, leader: LocalState, slot: SlotGeometry
                ) -> tuple[float, float, float]:
    """Follower minus slot (along, cross, up) in ``leader``'s frame, metres."""
    fwd, right = leader_frame(leader.course)
    dx, dy = own.x - leader.x, own.y - leader.y
    along = dx * fwd[0] + dy * fwd[1] - slot.along
    cross = dx * right[0] + dy * right[1] - slot.cross
    return along, cross, own.z - leader.z - slot.up


def no_targets(mode: Mode, reason: str, *, age: float = NAN, stale: bool = False,
               margin: float = 0.0,
               errors: tuple[float, float, float] = (NAN, NAN, NAN)) -> FormationOutput:
    """An output whose proposal has no targets (the rule engine decides what to fly)."""
    return FormationOutput(
        Proposal(Module.FORMATION, urgency=0.0, mode=mode, reason=reason),
        errors[0], errors[1], errors[2], age, stale, margin,
    )


def clamp(v: float, lo: float, hi: float) -> float:
    """``v`` limited to ``[lo, hi]``."""
    return lo if v < lo else hi if v > hi else v


def validate_limits(limits: AircraftLimits) -> None:
    """Raise :class:`ConfigError` unless ``limits`` describe a flyable aircraft."""
    vals = (limits.min_speed, limits.cruise_speed, limits.max_speed, limits.max_bank,
            limits.max_climb_rate, limits.max_sink_rate)
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
        raise ConfigError(f"aircraft limits must be finite numbers: {limits!r}", "limits")
    if not 0.0 < limits.min_speed <= limits.cruise_speed <= limits.max_speed:
        raise ConfigError(
            f"need 0 < min_speed <= cruise_speed <= max_speed, got {limits.min_speed}, "
            f"{limits.cruise_speed}, {limits.max_speed}", "limits")
    if not 0.0 < limits.max_bank < math.radians(80.0):
        raise ConfigError(f"max_bank {limits.max_bank!r} rad is not in (0, 80 deg)", "limits")
    if limits.max_climb_rate <= 0.0 or limits.max_sink_rate <= 0.0:
        raise ConfigError("max_climb_rate and max_sink_rate must be > 0", "limits")


P = TypeVar("P")


def build_params(cls: type[P], params: dict[str, Any], source: str) -> P:
    """Build the frozen parameter dataclass ``cls`` from ``params``, strictly.

    Unknown names, non-numbers (booleans included) and values the class rejects become one
    :class:`ConfigError` naming ``source`` and the field.
    """
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(
            f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}",
            source)
    for k, v in params.items():
        default = known[k].default
        if isinstance(default, bool):
            if not isinstance(v, bool):
                raise ConfigError(f"{k} must be true or false, got {v!r}", source)
        elif isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{k} must be a number, got {v!r}", source)
        elif default is not MISSING and not math.isfinite(v):
            raise ConfigError(f"{k} must be finite, got {v!r}", source)
    try:
        return cls(**{k: (v if isinstance(v, bool) else float(v)) for k, v in params.items()})
    except ConfigError as e:
        raise ConfigError(str(e), source) from e
    except (TypeError, ValueError) as e:
        raise ConfigError(str(e), source) from e


def require(cond: bool, message: str) -> None:
    """Parameter validation: raise :class:`ConfigError` with ``message`` unless ``cond``."""
    if not cond:
        raise ConfigError(message)
