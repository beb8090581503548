"""Tuning of the collision avoidance module, validated strictly at construction."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from supervisor.errors import ConfigError


@dataclass(frozen=True, slots=True)
class AvoidanceParams:
    """Sizes of the thesis's coordination spheres and how the module reacts to them.

    Distances in metres, times in seconds, angles in radians.

    ``personal_space``/``emergency_space``: radii of the spheres (Figure 4.6). Inside
    emergency space avoidance takes full control; inside personal space its output is merged
    with the formation's. ``synchronization_space``: peers closer than this are watched
    (taken into account when choosing a manoeuvre) but get no opinion; ``None`` means three
    times ``personal_space``.
    ``horizon_s``: look-ahead for conflict prediction and for scoring manoeuvres; a peer whose
    closest point of approach falls inside emergency space within the horizon is a threat
    (personal-space level) even when it is still far; within ``emergency_horizon_s`` it is
    an emergency. A predicted miss inside personal space (but outside emergency space) makes
    a threat only within ``personal_horizon_s``: straight-line extrapolation of two
    manoeuvring aircraft, e.g. through a formation turn or a join, predicts near misses
    further ahead that never happen.
    ``commit_s``: once a passing side is chosen for a peer it is held this long after the last
    tick that confirmed it, unless holding it would enter emergency space.
    ``vertical_separation``: vertical gap aimed for by the climb/descend detach manoeuvre in
    emergency space (``None``: ``personal_space``); must exceed ``emergency_space``.
    ``margin_per_second_of_age``: every second of data age (peer's and own) grows both
    spheres by this many metres, for the dead-reckoning error.
    ``max_heading_offset``/``heading_step``: candidate headings span this much either side of
    the current course on a fixed grid of this step. ``speed_samples``: evenly spaced
    candidate speeds in ``[min_speed, max_speed]`` (plus current and preferred speeds).
    ``step_s``: time step of the predicted trajectories. ``speed_change_rate`` (m/s^2) and
    ``turn_rate_fraction`` (of the bank-limited turn rate) are what the prediction assumes the
    autopilot achieves. ``peer_turn_extrapolation_s``: a peer's estimated turn rate is
    dead-reckoned for at most this long of its data age, then it is assumed straight: a turn
    rate estimated from a few course reports of a manoeuvring aircraft, extrapolated for
    seconds, swings its predicted position (and closest approach) about by tens of metres,
    and the age margin (always of the data's full age) covers what it may have done since.
    ``peer_coast_s``: a peer whose data is older than this is a *silent track*: it stays a
    hazard, dead-reckoned straight at its last course and speed, until it is surely clear
    (a dead follower's autopilot flies on by itself). ``max_age_margin``: the age margin
    never grows beyond this (m); ``None``: what it has grown to at ``peer_coast_s``, so a
    silent track keeps the margin it had (grown on for a minute it would be a ghost that
    pushes a whole formation apart; what it may really have done by then is far wider than
    any margin, which is what dropping it reasons about). ``silent_clear_s``: a silent track
    that has stayed beyond watch space this long is dropped. ``min_altitude``: lowest
    altitude (local ``z``, m) a descend may target; ``None``: no floor.
    """

    personal_space: float
    emergency_space: float
    synchronization_space: float | None = None
    horizon_s: float = 10.0
    emergency_horizon_s: float = 3.0
    personal_horizon_s: float = 5.0
    commit_s: float = 3.0
    vertical_separation: float | None = None
    margin_per_second_of_age: float = 5.0
    max_heading_offset: float = math.radians(120.0)
    heading_step: float = math.radians(10.0)
    speed_samples: int = 3
    step_s: float = 0.25
    speed_change_rate: float = 1.0
    turn_rate_fraction: float = 0.8
    peer_turn_extrapolation_s: float = 0.0
    peer_coast_s: float = 10.0
    max_age_margin: float | None = None
    silent_clear_s: float = 10.0
    min_altitude: float | None = None

    def __post_init__(self) -> None:
        def bad(field: str, why: str) -> ConfigError:
            value = getattr(self, field)
            return ConfigError(f"{why} (got {value!r})", source=f"avoidance.{field}")

        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name in (
                "synchronization_space",
                "vertical_separation",
                "min_altitude",
                "max_age_margin",
            ):
                continue
            if f.name == "speed_samples":
                if isinstance(value, bool) or not isinstance(value, int) or value < 2:
                    raise bad(f.name, "must be an integer >= 2")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise bad(f.name, "must be a number")
            if not math.isfinite(value):
                raise bad(f.name, "must be finite")
            if f.name != "min_altitude" and value < 0.0:
                raise bad(f.name, "must not be negative")
        for name in (
            "personal_space",
            "emergency_space",
            "horizon_s",
            "heading_step",
            "step_s",
            "speed_change_rate",
            "turn_rate_fraction",
            "peer_coast_s",
        ):
            if getattr(self, name) <= 0.0:
                raise bad(name, "must be positive")
        if self.emergency_space >= self.personal_space:
            raise bad("emergency_space", "must be smaller than personal_space")
        if self.synchronization_space is not None and (
            self.synchronization_space < self.personal_space
        ):
            raise bad("synchronization_space", "must not be smaller than personal_space")
        if self.vertical_separation is not None and (
            self.vertical_separation <= self.emergency_space
        ):
            raise bad("vertical_separation", "must be larger than emergency_space")
        if self.emergency_horizon_s > self.horizon_s:
            raise bad("emergency_horizon_s", "must not exceed horizon_s")
        if not self.emergency_horizon_s <= self.personal_horizon_s <= self.horizon_s:
            raise bad("personal_horizon_s", "must be between emergency_horizon_s and horizon_s")
        if self.step_s > self.horizon_s:
            raise bad("step_s", "must not exceed horizon_s")
        if self.turn_rate_fraction > 1.0:
            raise bad("turn_rate_fraction", "must be in (0, 1]")
        if not 0.0 < self.max_heading_offset <= math.pi:
            raise bad("max_heading_offset", "must be in (0, pi]")
        if self.heading_step > self.max_heading_offset:
            raise bad("heading_step", "must not exceed max_heading_offset")

    @property
    def watch_space(self) -> float:
        """The synchronization-space radius actually used (m)."""
        s = self.synchronization_space
        return 3.0 * self.personal_space if s is None else s

    @property
    def age_margin_max(self) -> float:
        """The largest age margin actually used (m): ``max_age_margin`` or, without it, the
        margin at ``peer_coast_s``."""
        m = self.max_age_margin
        return self.margin_per_second_of_age * self.peer_coast_s if m is None else m

    @property
    def detach_separation(self) -> float:
        """The vertical separation actually aimed for in emergency space (m)."""
        v = self.vertical_separation
        return self.personal_space if v is None else v

    @classmethod
    def from_mapping(cls, data: Mapping[str, object], source: str = "avoidance") -> AvoidanceParams:
        """Build from a parsed config table, rejecting unknown keys.

        Angles are given in degrees in config files (keys ending ``_deg``:
        ``max_heading_offset_deg``, ``heading_step_deg``) and converted here.
        """
        known = {f.name for f in fields(cls)}
        kwargs: dict[str, object] = {}
        for key, value in data.items():
            name = key
            if key in ("max_heading_offset_deg", "heading_step_deg"):
                name = key.removesuffix("_deg")
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ConfigError(f"must be a number (got {value!r})", f"{source}.{key}")
                value = math.radians(value)
            elif key in ("max_heading_offset", "heading_step"):
                raise ConfigError("give angles in degrees as '<name>_deg'", f"{source}.{key}")
            if name not in known:
                raise ConfigError(f"unknown key {key!r}", source)
            kwargs[name] = value
        for required in ("personal_space", "emergency_space"):
            if required not in kwargs:
                raise ConfigError(f"missing key {required!r}", source)
        try:
            return cls(**kwargs)  # type: ignore[arg-type]
        except ConfigError as exc:
            field = exc.source.split(".", 1)[1] if exc.source else ""
            raise ConfigError(str(exc).split(": ", 1)[-1], f"{source}.{field}") from exc
