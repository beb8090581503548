"""The collision avoidance module: assess every peer, choose a fixed-wing-flyable escape.

Thesis §4.3/§4.4: around each aircraft lie an *emergency space*, where collision avoidance
takes full control, and a *personal space*, where its output and the formation's have equal
priority and are merged. Chapter 4.4 asks for "a repel routine on the horizontal plane without
changing the altitude" or, in an emergency, "a more evasive manoeuvre like detach by climbing
or descending".

How it works, per tick (see docs/collision-avoidance.md for the reasoning):

1. *Assess.* Each peer is dead-reckoned from its time of validity to ``now`` (its data age);
   both spheres grow by ``margin_per_second_of_age`` per second of age (up to
   ``max_age_margin``). The peer's zone comes from its current distance and from its closest
   point of approach (CPA) within the horizon, so a peer on a collision course is a threat
   while still far away. A peer silent for longer than ``peer_coast_s`` stays a hazard as a
   *silent track* (straight on at its last course and speed) until it is surely clear.
2. *Resolve* (only with a peer in personal or emergency space). Candidate (ground course,
   ground speed) pairs on a fixed grid around the current course, the speeds within what the
   airspeed range ``[min_speed, max_speed]`` makes over the ground along each course in the
   wind (a fixed wing cannot stop), are flown forward over the horizon in the air mass with
   the bank-limited turn rate and scored: penetration of every watched peer's emergency and
   personal space (the velocity-obstacle test done by sampling, so it handles turns and
   several peers at once)
   plus deviation from the formation's ``preferred`` proposal, from the last output, a
   tie-break and the side commitment. The cheapest wins.
3. *Tie-break and commit.* The *passing side* of a candidate with respect to a peer is the
   side of the peer on which the relative motion passes. It is reciprocal: both aircraft of a
   pair compute the same side, so preferring "pass to the right" (aviation's head-on rule:
   each turns right) can never make two aircraft mirror each other into a collision. Once
   chosen, a side is held for ``commit_s`` after the last tick that confirmed it, unless
   holding it would enter emergency space. Co-located aircraft (no side defined) split by
   id: the lower id turns right, the higher left.
4. *Detach vertically* in emergency space: the aircraft that is above climbs and the one below
   descends; when they are within a quarter of the emergency radius of co-altitude the
   LOWER id counts as above, so it climbs and the higher id descends. The rule is
   antisymmetric, so both aircraft of a pair agree. Bounded by the climb/sink rates over the
   horizon and ``min_altitude``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np

from supervisor.avoidance.cpa import REL_SPEED_EPS, FloatArray, cpa_arrays
from supervisor.avoidance.fallback import (
    OffboardTracker,
    TrackedPeer,
    fallen_silent,
    lagging,
    reach_deviation,
)
from supervisor.avoidance.params import AvoidanceParams
from supervisor.avoidance.penetration import penetration_cost
from supervisor.avoidance.turns import turn_sines
from supervisor.errors import ConfigError
from supervisor.model import (
    AircraftLimits,
    LocalState,
    Mode,
    Module,
    OffboardLoss,
    Proposal,
    Zone,
    wrap_2pi,
    wrap_pi,
)
from supervisor.wind import Wind

#: Above this many peers :meth:`CollisionAvoidance.assess` uses numpy (measured break-even,
#: ``benchmarks/bench_modules.py``).
VECTOR_THRESHOLD = 16

#: Urgency of the proposal per worst zone (the rule engine blends on it).
URGENCY = {Zone.EMERGENCY: 1.0, Zone.PERSONAL: 0.5}

_ZONE_RANK = {Zone.EMERGENCY: 0, Zone.PERSONAL: 1, Zone.SYNCHRONIZATION: 2, Zone.FAR: 3}

# Cost weights of the resolution (dimensionless; penetrations are fractions of a radius).
# (the penetration weights are supervisor.avoidance.penetration's)
_W_HEADING = 1.0  # (heading - preferred)^2 / pi^2
_W_SPEED = 0.3  # ((speed - preferred) / speed range)^2
_W_PREVIOUS = 0.3  # (heading - last output)^2 / pi^2: no chatter between ticks
_W_COMMIT = 3.0  # per peer passed on the side opposite to the committed one
_W_RIGHT = 0.05  # per converging threat passed on its left: "each turns right"
_W_TIE = 1e-3  # co-located peers: split by id
_CLOSING_SPEED = 1.0  # m/s: below this a peer is station-keeping, not converging
_CLEAR_FACTOR = 1.25  # hysteresis on the predicted miss of a committed peer
# Relative speed (m/s) below which a peer is keeping station with us (a slot neighbour
# correcting its slot error), not in an encounter: no hysteresis for it.
_ENCOUNTER_SPEED = 3.0
#: a formation wish turning less than this off the current course is not checked apart
#: (:meth:`CollisionAvoidance._wish_conflicts`): in its slot a follower's wish is its course
_WISH_TURN = math.radians(10.0)
_SIDE_EPS = 1e-3  # |sin| of the angle below which a passing side is undefined


class Side(IntEnum):
    """Side of a peer on which own relative motion passes it."""

    LEFT = -1
    NONE = 0
    RIGHT = 1


@dataclass(frozen=True, slots=True)
class Threat:
    """One peer as the avoidance module sees it at ``now``.

    Distances in metres (``vertical_distance`` signed, positive when the peer is above),
    ``tcpa`` seconds from now (>= 0) and ``dcpa`` the miss distance, both from the projected
    states; ``age`` how old the peer's data is (s); ``zone`` already accounts for the age
    margin and for a predicted conflict within the horizon. ``silent``: the peer has not
    reported for longer than ``peer_coast_s`` and is a *silent track*, dead-reckoned
    straight from its last report (see :meth:`CollisionAvoidance.assess`).
    """

    peer_id: int
    distance: float
    horizontal_distance: float
    vertical_distance: float
    zone: Zone
    tcpa: float
    dcpa: float
    age: float
    silent: bool = False


@dataclass(frozen=True, slots=True)
class AvoidanceOutput:
    """Result of one :meth:`CollisionAvoidance.update`.

    ``proposal`` is ``None`` (no opinion) unless a peer is in personal or emergency space.
    ``threats`` has one entry per valid peer, worst first. ``resolution`` names what was done
    (``clear``, ``pass-right``, ``pass-left``, ``turn-right``/``turn-left`` for co-located
    peers, ``hold`` when no turn is needed, plus ``+climb``/``+descend``).
    ``predicted_separation`` is the smallest distance to a watched peer over the horizon if
    the proposal is flown (``inf`` without proposal).
    """

    proposal: Proposal | None
    threats: tuple[Threat, ...]
    worst_zone: Zone
    resolution: str
    predicted_separation: float = math.inf


@dataclass(slots=True)
class _Commit:
    value: int
    until: float


@dataclass(slots=True)
class _Silent:
    t: float  # time of validity of the last report: a newer one ends the silence
    far_since: float | None = None  # since when the track has been beyond watch space


@dataclass(slots=True)
class _Assessment:
    """One tick's assessment: the peers projected to now, their margins and zones.

    The positions and velocities are numpy arrays only when something asks for them
    (:attr:`pos`, :attr:`vel`): with a few peers most ticks resolve nothing, and building
    the arrays cost more than the rest of the assessment. The scalar path gives them as
    rows (``rows``, each ``(x, y, z, ve, vn, vs)``) and its margins as a list of floats;
    the vector path gives arrays. Either way the arrays hold the same float64 values.
    """

    own: LocalState
    threats: list[Threat]
    ids: list[int]
    #: each peer's ``(x, y, z, ve, vn, vs)`` projected to now (scalar path), or None
    rows: list[tuple[float, float, float, float, float, float]] | None
    margin: list[float] | FloatArray  # (n,): a list on the scalar path
    zones: list[Zone]
    #: index -> (H, K, 3) positions at the resolution's sample times of the peers tracked
    #: along a known path (``fallback``), one row per hypothesis: kept clear of every one
    paths: dict[int, FloatArray] = field(default_factory=dict)
    _pos: FloatArray | None = None  # (n, 3) peers projected to now
    _vel: FloatArray | None = None  # (n, 3)

    @property
    def pos(self) -> FloatArray:
        """(n, 3) the peers' positions projected to now."""
        if self._pos is None:
            self._arrays()
        assert self._pos is not None
        return self._pos

    @property
    def vel(self) -> FloatArray:
        """(n, 3) the peers' velocities."""
        if self._vel is None:
            self._arrays()
        assert self._vel is not None
        return self._vel

    def margins(self) -> FloatArray:
        """(n,) the margins as an array (the same float64 values)."""
        return np.asarray(self.margin, dtype=np.float64)

    def _arrays(self) -> None:
        rows = self.rows or []
        n = len(self.ids)
        # the same float64 arrays the rows assigned into np.empty made
        self._pos = np.array([r[:3] for r in rows], dtype=np.float64).reshape(n, 3)
        self._vel = np.array([r[3:] for r in rows], dtype=np.float64).reshape(n, 3)


def unique_speeds(samples: FloatArray, current: float, preferred: float) -> FloatArray:
    """``np.unique`` of the speed samples and the current and preferred speeds: each once,
    ascending (the same array: these are finite, positive speeds, so sorting a set of them
    is what np.unique does). Without np.unique's own overhead, and without its first call
    importing ``numpy.ma`` in the middle of a flight (about 40 ms, once per process)."""
    return np.array(sorted({*samples.tolist(), current, preferred}), dtype=np.float64)


def _ranked(threats: Iterable[Threat]) -> list[Threat]:
    """Threats worst first: by zone, then distance, then peer id (deterministic)."""
    return sorted(threats, key=lambda th: (_ZONE_RANK[th.zone], th.distance, th.peer_id))


def _ground_bounds(
    headings: FloatArray, wind: Wind | None, lim: AircraftLimits
) -> tuple[FloatArray, FloatArray]:
    """:func:`supervisor.wind.ground_speed_bounds` of every course in ``headings`` at once.

    The airspeed range turned into ground speed along each course (``sqrt(V_a^2 -
    W_cross^2) + W_along``, never negative); in still air the airspeed range itself.
    """
    if wind is None:
        return np.full(headings.shape, lim.min_speed), np.full(headings.shape, lim.max_speed)
    fx, fy = np.sin(headings), np.cos(headings)
    along = wind.east * fx + wind.north * fy
    cross2 = (wind.east * fy - wind.north * fx) ** 2
    lo = np.sqrt(np.maximum(lim.min_speed * lim.min_speed - cross2, 0.0)) + along
    hi = np.sqrt(np.maximum(lim.max_speed * lim.max_speed - cross2, 0.0)) + along
    return np.maximum(lo, 0.0), np.maximum(hi, 0.0)


class CollisionAvoidance:
    """Per-aircraft collision avoidance (one instance per supervisor, ``own_id`` its drone).

    Keeps only the side/vertical commitments, the last output and the silent tracks (which
    report each silence started from, and since when it has been far) between ticks;
    everything else is computed from the arguments. Time is passed in (``now``); never read here.
    ``counters`` books rejected input and decisions for the status report.
    """

    def __init__(self, own_id: int, limits: AircraftLimits, params: AvoidanceParams) -> None:
        if isinstance(own_id, bool) or not isinstance(own_id, int):
            raise ConfigError(f"own id must be an integer (got {own_id!r})", "avoidance.own_id")
        if not 0.0 < limits.min_speed <= limits.max_speed:
            raise ConfigError(
                f"need 0 < min_speed <= max_speed (got {limits.min_speed}, {limits.max_speed})",
                "avoidance.limits",
            )
        self.own_id = own_id
        self.limits = limits
        self.params = params
        self.counters: dict[str, int] = {
            "ticks": 0,
            "rejected_own": 0,
            "rejected_peer": 0,
            "rejected_wind": 0,
            "silent_tracked": 0,
            "silent_dropped_clear": 0,
            "silent_dropped_far": 0,
            "offboard_loss_tracked": 0,
            "fallen_silent_ticks": 0,
            "emergency_ticks": 0,
            "personal_ticks": 0,
            "wish_conflict_ticks": 0,
            "side_switches": 0,
        }
        self._sides: dict[int, _Commit] = {}
        self._vertical: dict[int, _Commit] = {}
        self._silent: dict[int, _Silent] = {}
        self._dropped: dict[int, float] = {}  # peer -> time of validity of the dropped report
        self._last_heading: float | None = None
        self._last_time: float = -math.inf
        n = max(1, math.ceil(params.horizon_s / params.step_s - 1e-9))
        self._times = params.step_s * np.arange(1, n + 1, dtype=float)
        self._mid_times = self._times - 0.5 * params.step_s
        self._speed_frac = np.linspace(0.0, 1.0, params.speed_samples)
        #: Peers that give way to this aircraft (a formation leader's followers): they keep
        #: out of its personal space, so it reacts to them only in emergency space and flies
        #: the predictable path their formation keeping relies on.
        self.give_way: frozenset[int] = frozenset()
        self._offboard = OffboardTracker(limits)
        #: The peers whose supervisor fell silent this tick (``fallback.fallen_silent``),
        #: with how long their autopilot has flown on its own (s): none of them gives way.
        self._fallen: dict[int, float] = {}
        #: The peers heard later than the rest this tick (``fallback.lagging``): only such a
        #: follower on a collision course is not counted on to give way.
        self._lagging: frozenset[int] = frozenset()

    @property
    def offboard_losses(self) -> Mapping[int, OffboardLoss]:
        """What each peer's autopilot does when its supervisor falls silent (the formation
        file's ``offboard_loss``): a peer silent for longer than its command timeout plus
        ``fallback.OFFBOARD_LOSS_GRACE_S`` more than the freshest other peer (so it is that
        aircraft, not this one's radio) is tracked flying it, along its whole predicted
        path (``supervisor.avoidance.fallback``)."""
        return self._offboard.losses

    @offboard_losses.setter
    def offboard_losses(self, losses: Mapping[int, OffboardLoss]) -> None:
        self._offboard.losses = losses

    def reset(self) -> None:
        """Forget commitments and the last output (e.g. after the supervisor re-engages)."""
        self._sides.clear()
        self._vertical.clear()
        self._silent.clear()
        self._dropped.clear()
        self._offboard.reset()
        self._fallen = {}
        self._lagging = frozenset()
        self._last_heading = None
        self._last_time = -math.inf

    # ------------------------------------------------------------------ assessment

    def assess(
        self,
        own: LocalState,
        peers: Mapping[int, LocalState],
        now: float,
        extra_margin: float = 0.0,
        estimates: Mapping[int, LocalState] | None = None,
        *,
        wind: Wind | None = None,
    ) -> list[Threat]:
        """One :class:`Threat` per valid peer (own id and non-finite states skipped), worst first.

        ``extra_margin`` (m) grows both spheres, e.g. when the rule engine knows the link is
        degraded. ``estimates`` maps peer ids to states a better model has already projected
        to ``now`` (the formation controller's estimate of the leader, which knows its turn):
        used instead of this module's straight-line projection, with the margin still grown
        by the age of the data in ``peers``.

        A peer silent for longer than ``peer_coast_s`` stays a hazard as a *silent track*
        (``Threat.silent``): dead-reckoned straight at its last course and speed, holding
        its altitude (or where ``estimates`` or its autopilot's offboard-loss track has it),
        with the age margin it had (at most ``max_age_margin``). It is dropped
        once surely clear: when the own aircraft is outside everything the peer can have
        reached (a fixed wing at most ``max_speed`` through the air, drifting with ``wind``)
        plus personal space, for the whole horizon, and moving away; or when the track has
        been beyond watch space for ``silent_clear_s``. A newer report ends the silence.
        ``wind`` (the own wind estimate, ``None``: still air) only moves that reachable set.
        """
        a = self._assess(own, peers, now, extra_margin, estimates, self._wind_ok(wind))
        return [] if a is None else a.threats

    def _wind_ok(self, wind: Wind | None) -> Wind | None:
        if wind is None:
            return None
        if math.isfinite(wind.east) and math.isfinite(wind.north):
            return wind
        self.counters["rejected_wind"] += 1
        return None

    def _forget_absent(self, peers: Mapping[int, LocalState]) -> None:
        for store in (self._silent, self._dropped):
            for pid in [k for k in store if k not in peers]:
                del store[pid]

    def _silent_track(
        self,
        pid: int,
        s: LocalState,
        own: LocalState,
        age: float,
        own_margin: float,
        now: float,
        wind: Wind | None,
    ) -> LocalState | None:
        """The state a silent peer is tracked with, or None once it is surely clear."""
        if self._dropped.get(pid) == s.t:
            return None
        track = self._silent.get(pid)
        if track is None or track.t != s.t:
            track = self._silent[pid] = _Silent(s.t)
            self._dropped.pop(pid, None)
            self.counters["silent_tracked"] += 1
        p = self.params
        # Everything it can have reached, and will reach over the horizon: a disc around its
        # last position drifting with the air mass, growing at its top airspeed.
        we, wn = (wind.east, wind.north) if wind is not None else (0.0, 0.0)
        rx, ry = own.x - (s.x + we * age), own.y - (s.y + wn * age)
        reach = self.limits.max_speed * (age + p.horizon_s) + p.personal_space + own_margin
        opening = rx * (own.ve - we) + ry * (own.vn - wn) > 0.0
        dropped = None
        if opening and math.hypot(rx, ry) > reach:
            dropped = "silent_dropped_clear"
        elif track.far_since is not None and now - track.far_since >= p.silent_clear_s:
            dropped = "silent_dropped_far"
        if dropped is not None:
            self.counters[dropped] += 1
            del self._silent[pid]
            self._dropped[pid] = s.t
            return None
        # Flies on: straight at its last course and speed; its climb extrapolated no longer
        # than the data is trusted, then level (an autopilot holds its last altitude).
        return replace(
            s, turn_rate=0.0, vertical_speed=0.0, z=s.z + s.vertical_speed * p.peer_coast_s
        )

    def _tracked(self, own: LocalState, peers: Mapping[int, LocalState], now: float,
                 wind: Wind | None) -> dict[int, TrackedPeer]:
        """The peers tracked flying their offboard-loss action, their paths at the
        resolution's sample times (``OffboardTracker.track``); counted once per silence."""
        if not self._offboard.losses:
            return {}
        before = self._offboard.started
        we, wn = (wind.east, wind.north) if wind is not None else (0.0, 0.0)
        others = {pid: s for pid, s in peers.items() if pid != self.own_id}
        out = self._offboard.track(own, others, now, now + self._times, we, wn)
        self.counters["offboard_loss_tracked"] += self._offboard.started - before
        return out

    def _apply_paths(self, a: _Assessment,
                     tracked: Mapping[int, TrackedPeer],
                     silent: list[bool]) -> None:
        """Zones of the peers tracked along a known path from their closest approach to this
        aircraft (flying straight on) over the horizon, not from a straight line through
        their present state (a loitering peer turns across the formation within it), their
        margins grown by the model's error."""
        if not tracked:
            return
        own, t = a.own, self._times
        ox = own.x + own.ve * t
        oy = own.y + own.vn * t
        oz = own.z + own.vertical_speed * t
        threats = {th.peer_id: th for th in a.threats}
        for i, pid in enumerate(a.ids):
            if pid not in tracked:
                continue
            path = a.paths[i] = tracked[pid].path
            a.margin[i] += tracked[pid].margin
            dist = np.sqrt((path[:, :, 0] - ox) ** 2 + (path[:, :, 1] - oy) ** 2
                           + (path[:, :, 2] - oz) ** 2).min(axis=0)  # (K,)
            k = int(np.argmin(dist))
            th = threats[pid]
            tcpa, dcpa = float(t[k]), float(dist[k])
            if th.distance <= dcpa:
                tcpa, dcpa = 0.0, th.distance
            zone = self._classify(pid, th.distance, tcpa, dcpa, float(a.margin[i]), silent[i],
                                  math.inf)
            threats[pid] = replace(th, zone=zone, tcpa=tcpa, dcpa=dcpa)
            a.zones[i] = zone
        a.threats = _ranked(threats.values())

    def _apply_unknown_plans(self, a: _Assessment,
                             tracked: Mapping[int, TrackedPeer]) -> None:
        """Margins of the peers that fell silent flying a plan nobody here knows (their
        autopilot's ``own_plan``, or no ``offboard_loss`` entry), grown to everything their
        autopilot can have turned to since it took over (``fallback.reach_deviation`` at
        their last speed and the airframe's bank limit), on top of the age margin: a straight
        line is right only while the autopilot still holds the last targets. Until the
        peer is a silent track (``peer_coast_s``): the first seconds, when its neighbours
        are closest, are what the margin is for; a margin around a straight line flown on
        for longer marks nothing (on the bench a dead aircraft came to 11.7 m of its leader
        while the line was 115 m off), and kept the re-formed formation 84 m from an old
        leader that had only lost its radio."""
        if not self._fallen:
            return
        threats = {th.peer_id: th for th in a.threats}
        changed = False
        for i, pid in enumerate(a.ids):
            on_its_own = self._fallen.get(pid)
            th = threats[pid]
            if on_its_own is None or pid in tracked or th.silent:
                continue
            speed = float(np.hypot(a.vel[i, 0], a.vel[i, 1]))
            a.margin[i] += reach_deviation(speed, self.limits.max_turn_rate(speed), on_its_own)
            zone = self._classify(pid, th.distance, th.tcpa, th.dcpa, float(a.margin[i]),
                                  True, math.inf)
            threats[pid] = replace(th, zone=zone)
            a.zones[i] = zone
            changed = True
        if changed:
            a.threats = _ranked(threats.values())

    def _note_far(self, a: _Assessment, now: float) -> None:
        for th in a.threats:
            if th.silent:
                track = self._silent[th.peer_id]
                if th.zone is not Zone.FAR:
                    track.far_since = None
                elif track.far_since is None:
                    track.far_since = now

    def _assess(
        self,
        own: LocalState,
        peers: Mapping[int, LocalState],
        now: float,
        extra_margin: float,
        estimates: Mapping[int, LocalState] | None = None,
        wind: Wind | None = None,
    ) -> _Assessment | None:
        if not own.is_finite() or not math.isfinite(now):
            self.counters["rejected_own"] += 1
            return None
        self._expire(now)
        if not math.isfinite(extra_margin) or extra_margin < 0.0:
            extra_margin = 0.0
        own_now = own.predict(now)
        own_margin = extra_margin + self.params.margin_per_second_of_age * max(0.0, now - own.t)
        ids: list[int] = []
        states: list[LocalState] = []
        turn_cap = self.params.peer_turn_extrapolation_s
        coast = self.params.peer_coast_s
        ages: list[float] = []
        silent: list[bool] = []
        if self._silent or self._dropped:
            self._forget_absent(peers)
        report_ages = {pid: now - s.t for pid, s in peers.items() if pid != self.own_id}
        self._fallen = fallen_silent(report_ages, self._offboard.losses)
        self._lagging = lagging(report_ages) if self.give_way else frozenset()
        if self._fallen:
            self.counters["fallen_silent_ticks"] += 1
        tracked = self._tracked(own_now, peers, now, wind)
        fallbacks = {pid: tp.state for pid, tp in tracked.items()}
        for pid, s in peers.items():
            if pid == self.own_id:
                continue
            if not s.is_finite():
                self.counters["rejected_peer"] += 1
                continue
            age = now - s.t  # of the data as received: the margin grows with it
            if age > coast:
                track = self._silent_track(pid, s, own_now, age, own_margin, now, wind)
                if track is None:
                    continue  # surely clear: dropped
                # a better model's projection (the formation's leader estimate, an announced
                # path) still stands once the peer is silent: starting a straight line from
                # the last report instead made the leader jump 40 m onto a follower in a
                # blackout, an emergency that did not exist
                better = fallbacks.get(pid) or (estimates.get(pid) if estimates else None)
                ids.append(pid)
                states.append(better if better is not None and better.is_finite() else track)
                ages.append(age)
                silent.append(True)
                continue
            if pid in self._silent or pid in self._dropped:  # heard again
                self._silent.pop(pid, None)
                self._dropped.pop(pid, None)
            better = fallbacks.get(pid) or (estimates.get(pid) if estimates else None)
            if better is not None and better.is_finite():
                s = better  # already projected by a better model: keep the data's age
            elif s.turn_rate != 0.0 and age > turn_cap:
                q = s.predict(s.t + turn_cap)  # then replace(q, turn_rate=0.0), inlined
                s = type(q)(q.x, q.y, q.z, q.ground_speed, q.course, q.vertical_speed, q.t,
                            0.0)
            ids.append(pid)
            states.append(s)
            ages.append(age)
            silent.append(False)
        if len(states) > VECTOR_THRESHOLD:
            a = self._assess_vector(own_now, ids, states, now, own_margin, ages, silent)
        else:
            a = self._assess_scalar(own_now, ids, states, now, own_margin, ages, silent)
        self._apply_paths(a, tracked, silent)
        self._apply_unknown_plans(a, tracked)
        if self._silent:
            self._note_far(a, now)
        return a

    def _classify(
        self,
        pid: int,
        d: float,
        tcpa: float,
        dcpa: float,
        margin: float,
        silent: bool = False,
        rel_speed: float = math.inf,
    ) -> Zone:
        """Zone of a peer from its current distance and its CPA within the horizon.

        A predicted miss inside emergency space within ``emergency_horizon_s`` is an
        emergency; a predicted miss inside emergency space within ``horizon_s`` (a collision
        course), or inside personal space within ``personal_horizon_s``, makes the
        peer a personal-space threat. A peer with a live side commitment keeps being a
        threat until its predicted miss clears personal space by ``_CLEAR_FACTOR`` (hysteresis,
        so the escape is not dropped the tick it first looks sufficient), but only in an
        encounter (relative speed ``rel_speed`` above ``_ENCOUNTER_SPEED``): a slot neighbour
        keeping station 25 m away would otherwise stay a threat for ever once it had been one
        (25 m is inside 1.25 x (20 m + margin)), and avoidance would hold the formation off
        its slots half the time. A peer in
        :attr:`give_way` is never worse than watched until it is an emergency, unless it is
        a silent track or has fallen silent (``fallback.fallen_silent``): a follower that no
        longer reports cannot be giving way either (a leader that still counted on a
        follower dead for 4 s let it fly into 6 m). Nor one on a collision course (a
        predicted miss inside emergency space within the horizon) that is heard later than
        the rest of the formation (``fallback.lagging``): one whose supervisor died a second
        ago, overtaking its leader at 28 m/s, is not heard to be dead for 2 s more (the
        leader reacted 2 s before the closest approach and came to 9.8 m). A follower
        heard like the others is alive and giving way: on a 3 s link the leader dodging
        every predicted miss of its followers on 3 s old data threw the formation into
        disorder and two followers to 5.3 m (``v3_delay3``).
        """
        zone = self._zone(pid, d, tcpa, dcpa, margin, rel_speed)
        if zone is Zone.PERSONAL and pid in self.give_way and not silent \
                and pid not in self._fallen and not (
                    pid in self._lagging and dcpa < self.params.emergency_space + margin
                    and tcpa <= self.params.horizon_s):
            return Zone.SYNCHRONIZATION
        return zone

    def _zone(
        self, pid: int, d: float, tcpa: float, dcpa: float, margin: float, rel_speed: float
    ) -> Zone:
        p = self.params
        emergency = p.emergency_space + margin
        personal = p.personal_space + margin
        if d < emergency:
            return Zone.EMERGENCY
        if d < personal:
            return Zone.PERSONAL
        if tcpa <= p.horizon_s:
            if dcpa < emergency and tcpa <= p.emergency_horizon_s:
                return Zone.EMERGENCY
            if pid in self._sides and rel_speed > _ENCOUNTER_SPEED:
                personal *= _CLEAR_FACTOR
            if dcpa < emergency or (dcpa < personal and tcpa <= p.personal_horizon_s):
                return Zone.PERSONAL
        if d < p.watch_space + margin:
            return Zone.SYNCHRONIZATION
        return Zone.FAR

    def _assess_scalar(
        self,
        own: LocalState,
        ids: list[int],
        states: list[LocalState],
        now: float,
        own_margin: float,
        ages: list[float],
        silent: list[bool],
    ) -> _Assessment:
        rows: list[tuple[float, float, float, float, float, float]] = []
        margins: list[float] = []
        threats: list[Threat] = []
        rate = self.params.margin_per_second_of_age
        cap = self.params.age_margin_max
        # own velocity once (the properties compute a sine or cosine per read)
        ox, oy, oz = own.x, own.y, own.z
        ove, ovn, ovs = own.ve, own.vn, own.vertical_speed
        eps2 = REL_SPEED_EPS * REL_SPEED_EPS
        for i, (pid, s) in enumerate(zip(ids, states, strict=True)):
            age = ages[i]
            q = s.predict(now)
            m = own_margin + min(rate * max(0.0, age), cap)
            dx, dy, dz = q.x - ox, q.y - oy, q.z - oz
            dh = math.hypot(dx, dy)
            d = math.sqrt(dh * dh + dz * dz)
            qve, qvn, qvs = q.ve, q.vn, q.vertical_speed
            # cpa(own, q), written out on the velocities read once
            vx, vy, vz = qve - ove, qvn - ovn, qvs - ovs
            vv = vx * vx + vy * vy + vz * vz
            if vv < eps2:
                tcpa, dcpa = 0.0, math.sqrt(dx * dx + dy * dy + dz * dz)
            else:
                tcpa = -(dx * vx + dy * vy + dz * vz) / vv
                if tcpa <= 0.0:
                    tcpa, dcpa = 0.0, math.sqrt(dx * dx + dy * dy + dz * dz)
                else:
                    cx, cy, cz = dx + vx * tcpa, dy + vy * tcpa, dz + vz * tcpa
                    dcpa = math.sqrt(cx * cx + cy * cy + cz * cz)
            rel_speed = math.sqrt(
                (qve - ove) ** 2
                + (qvn - ovn) ** 2
                + (qvs - ovs) ** 2
            )
            threats.append(
                Threat(
                    pid,
                    d,
                    dh,
                    dz,
                    self._classify(pid, d, tcpa, dcpa, m, silent[i], rel_speed),
                    tcpa,
                    dcpa,
                    age,
                    silent[i],
                )
            )
            rows.append((q.x, q.y, q.z, qve, qvn, qvs))
            margins.append(m)
        zones = [th.zone for th in threats]
        return _Assessment(own, _ranked(threats), ids, rows, margins, zones)

    def _assess_vector(
        self,
        own: LocalState,
        ids: list[int],
        states: list[LocalState],
        now: float,
        own_margin: float,
        ages: list[float],
        silent: list[bool],
    ) -> _Assessment:
        raw = np.array(
            [
                (s.x, s.y, s.z, s.ground_speed, s.course, s.vertical_speed, s.t, s.turn_rate)
                for s in states
            ]
        )
        x, y, z, v, c, vs, t, w = raw.T
        dt = now - t
        turning = np.abs(w) >= 1e-6
        w_safe = np.where(turning, w, 1.0)
        c2 = np.where(turning, c + w * dt, c)
        sc, cc = np.sin(c), np.cos(c)
        dx = np.where(turning, v / w_safe * (cc - np.cos(c2)), v * sc * dt)
        dy = np.where(turning, v / w_safe * (np.sin(c2) - sc), v * cc * dt)
        dx = np.where(dt == 0.0, 0.0, dx)
        dy = np.where(dt == 0.0, 0.0, dy)
        c2 = np.where(dt == 0.0, c, c2)
        pos = np.column_stack((x + dx, y + dy, z + vs * dt))
        vel = np.column_stack((v * np.sin(c2), v * np.cos(c2), vs))
        own_pos = np.array([own.x, own.y, own.z])
        own_vel = np.array([own.ve, own.vn, own.vertical_speed])
        rel = pos - own_pos
        tcpa, dcpa = cpa_arrays(rel, vel - own_vel)
        rel_speed = np.linalg.norm(vel - own_vel, axis=1)
        dh = np.hypot(rel[:, 0], rel[:, 1])
        d = np.sqrt(dh * dh + rel[:, 2] * rel[:, 2])
        age = np.array(ages)
        margin = own_margin + np.minimum(
            self.params.margin_per_second_of_age * np.maximum(0.0, age),
            self.params.age_margin_max,
        )
        threats = [
            Threat(
                pid,
                float(d[i]),
                float(dh[i]),
                float(rel[i, 2]),
                self._classify(
                    pid,
                    float(d[i]),
                    float(tcpa[i]),
                    float(dcpa[i]),
                    float(margin[i]),
                    silent[i],
                    float(rel_speed[i]),
                ),
                float(tcpa[i]),
                float(dcpa[i]),
                float(age[i]),
                silent[i],
            )
            for i, pid in enumerate(ids)
        ]
        zones = [th.zone for th in threats]
        return _Assessment(own, _ranked(threats), ids, None, margin, zones, _pos=pos, _vel=vel)

    # ------------------------------------------------------------------ update

    def update(
        self,
        own: LocalState,
        peers: Mapping[int, LocalState],
        now: float,
        preferred: Proposal | None = None,
        extra_margin: float = 0.0,
        estimates: Mapping[int, LocalState] | None = None,
        *,
        wind: Wind | None = None,
        rejoining: bool = False,
    ) -> AvoidanceOutput:
        """Assess the peers and, if any is in personal or emergency space, propose an escape.

        ``preferred`` is what the formation module wants (its heading/speed/altitude are the
        reference the escape deviates from as little as safety allows); ``None`` means "keep
        the current course, speed and altitude"; ``estimates`` as in :meth:`assess`.
        ``wind`` is the own wind estimate (``None``: still air, or none yet): the escape is
        still a ground course and ground speed, but its speeds are sampled within what the
        airspeed range makes over the ground along each course (above ``max_speed`` with a
        tailwind, below ``min_speed`` into a headwind) and its trajectories are flown in the
        air mass; a non-finite wind is counted and taken as none. Never
        raises on bad states: a non-finite own state gives no opinion (``resolution ==
        "invalid-own-state"``), non-finite peers are skipped; both are counted.
        ``rejoining``: the formation's wish is a rejoin from far off its slot; then a wish
        that would fly into a peer's personal space keeps that peer a threat
        (:meth:`_wish_conflicts`). Not in a formation's slot keeping: with slots 25 m apart
        and 20 m of personal space every correction would.
        """
        self.counters["ticks"] += 1
        wind = self._wind_ok(wind)
        a = self._assess(own, peers, now, extra_margin, estimates, wind)
        if a is None:
            return AvoidanceOutput(None, (), Zone.FAR, "invalid-own-state")
        threats = tuple(a.threats)
        worst = threats[0].zone if threats else Zone.FAR
        conflict = (self._wish_conflicts(a, preferred)
                    if rejoining and worst not in URGENCY else None)
        if conflict is not None:
            # Clear as it flies now, but what the formation wants would fly into a peer's
            # personal space: releasing now would hand the aircraft to that wish, and it
            # would be back here next tick (a follower rejoining across its neighbour
            # chattered between the two into emergency space). That peer is a
            # personal-space threat (for the rules too) until the wish clears it.
            self.counters["wish_conflict_ticks"] += 1
            worst = Zone.PERSONAL
            a.threats = _ranked(replace(th, zone=Zone.PERSONAL) if th.peer_id == conflict
                                else th for th in a.threats)
            a.zones = [Zone.PERSONAL if pid == conflict else z
                       for pid, z in zip(a.ids, a.zones, strict=True)]
            threats = tuple(a.threats)
        if worst not in URGENCY:
            self._last_heading = None
            return AvoidanceOutput(None, threats, worst, "clear")
        self.counters["emergency_ticks" if worst is Zone.EMERGENCY else "personal_ticks"] += 1
        return self._resolve(a, now, worst, preferred, wind)

    def _wish_conflicts(self, a: _Assessment, preferred: Proposal | None) -> int | None:
        """The peer, not already a threat, that flying ``preferred`` (the formation's
        heading and speed, when it asks for a turn of more than ``_WISH_TURN``) instead of
        the current velocity would bring inside its personal space plus margin within the
        personal horizon, closer than the current course passes it; None if there is none."""
        if preferred is None or preferred.heading is None or not math.isfinite(
                preferred.heading) or not a.ids:
            return None
        own = a.own
        if abs(wrap_pi(preferred.heading - own.course)) < _WISH_TURN:
            return None
        speed = preferred.speed if preferred.speed is not None and math.isfinite(
            preferred.speed) else own.ground_speed
        speed = max(speed, 0.0)
        wish_vel = np.array([speed * math.sin(preferred.heading),
                             speed * math.cos(preferred.heading), own.vertical_speed])
        tcpa, dcpa = cpa_arrays(a.pos - np.array([own.x, own.y, own.z]), a.vel - wish_vel)
        by_id = {th.peer_id: th for th in a.threats}
        p = self.params
        for i, pid in enumerate(a.ids):
            th = by_id[pid]
            if th.zone not in URGENCY and tcpa[i] <= p.personal_horizon_s and \
                    dcpa[i] < min(p.personal_space + a.margin[i], th.dcpa):
                return pid
        return None

    def _expire(self, now: float) -> None:
        for store in (self._sides, self._vertical):
            for pid in [k for k, c in store.items() if c.until < now]:
                del store[pid]

    def _vertical_plan(
        self, a: _Assessment, now: float, worst: Zone, preferred: Proposal | None
    ) -> tuple[float | None, int]:
        """Target altitude (None: no opinion) and the detach direction (+1/-1, 0 = none)."""
        own, p, lim = a.own, self.params, self.limits
        pref_alt = None
        if preferred is not None and preferred.altitude is not None:
            pref_alt = preferred.altitude if math.isfinite(preferred.altitude) else None
        index = {pid: i for i, pid in enumerate(a.ids)}
        if worst is not Zone.EMERGENCY:
            if pref_alt is None:
                return None, 0
            # Horizontal repel only: never close the vertical gap to a peer in personal space.
            for th in a.threats:
                if th.zone not in URGENCY:
                    break
                pz = float(a.pos[index[th.peer_id], 2])
                if abs(pref_alt - pz) < abs(own.z - pz):
                    return own.z, 0
            return pref_alt, 0
        emergencies = [th for th in a.threats if th.zone is Zone.EMERGENCY]
        first = emergencies[0]
        direction = self._detach_direction(first, own, float(a.pos[index[first.peer_id], 2]))
        sep = p.detach_separation
        target = own.z
        for th in emergencies:
            pz = float(a.pos[index[th.peer_id], 2])
            target = max(target, pz + sep) if direction > 0 else min(target, pz - sep)
        for th in emergencies:
            self._vertical[th.peer_id] = _Commit(direction, now + p.commit_s)
        target = min(
            max(target, own.z - lim.max_sink_rate * p.horizon_s),
            own.z + lim.max_climb_rate * p.horizon_s,
        )
        if p.min_altitude is not None:
            target = max(target, min(p.min_altitude, own.z))
        return target, direction

    def _detach_direction(self, th: Threat, own: LocalState, peer_z: float) -> int:
        committed = self._vertical.get(th.peer_id)
        if committed is not None:
            return committed.value
        bias = 0.25 * self.params.emergency_space
        lower_id = self.own_id < th.peer_id
        s = (own.z - peer_z) + (bias if lower_id else -bias)
        if s == 0.0:
            return 1 if lower_id else -1
        return 1 if s > 0.0 else -1

    def _resolve(
        self,
        a: _Assessment,
        now: float,
        worst: Zone,
        preferred: Proposal | None,
        wind: Wind | None = None,
    ) -> AvoidanceOutput:
        own, p, lim = a.own, self.params, self.limits
        altitude, direction = self._vertical_plan(a, now, worst, preferred)

        # Watched peers: everything not FAR.
        watch = [i for i, zone in enumerate(a.zones) if zone is not Zone.FAR]
        threat_idx = [i for i in watch if a.zones[i] in URGENCY]
        pos, vel, margin = a.pos[watch], a.vel[watch], a.margins()[watch]
        wids = [a.ids[i] for i in watch]
        is_threat = np.array([a.zones[i] in URGENCY for i in watch])

        # Candidate headings: fixed grid (multiples of heading_step) around the course, plus
        # the course itself and the preferred heading.
        course = own.course
        step = p.heading_step
        k = math.floor(p.max_heading_offset / step + 1e-9)
        base = round(course / step) * step
        heads = [
            base + j * step
            for j in range(-k, k + 1)
            if abs(wrap_pi(base + j * step - course)) <= p.max_heading_offset + 1e-9
        ]
        heads.append(course)
        pref_heading = course
        if (
            preferred is not None
            and preferred.heading is not None
            and math.isfinite(preferred.heading)
        ):
            pref_heading = preferred.heading
            heads.append(pref_heading)
        headings = np.array(heads)
        dpsi = np.array([wrap_pi(h - course) for h in heads])

        # Candidate speeds: over the ground (the trajectories are flown over the ground), so
        # per heading within that heading's ground-speed bounds in the wind (the airspeed
        # range itself in still air), plus the current and preferred speeds clamped into them.
        lo, hi = _ground_bounds(headings, wind, lim)
        gs_now = own.ground_speed
        pref_speed = gs_now
        if preferred is not None and preferred.speed is not None and math.isfinite(preferred.speed):
            pref_speed = preferred.speed
        pref_h = np.clip(pref_speed, lo, hi)  # (nh,)
        cur_h = np.clip(gs_now, lo, hi)
        if wind is None:  # the same speeds along every course: each once, as a row
            row = unique_speeds(lo[0] + (hi[0] - lo[0]) * self._speed_frac,
                                float(cur_h[0]), float(pref_h[0]))
            speeds = np.broadcast_to(row, (len(heads), len(row)))  # (nh, ns)
        else:
            cols = [lo[:, None] + (hi - lo)[:, None] * self._speed_frac[None, :], cur_h[:, None]]
            if not np.array_equal(pref_h, cur_h):
                cols.append(pref_h[:, None])
            speeds = np.sort(np.concatenate(cols, axis=1), axis=1)  # (nh, ns)

        # Own predicted trajectories, flown in the air mass and carried by the wind: the
        # heading turns at the bank-limited rate onto the one that flies the candidate's
        # course, the airspeed ramps to the one that flies its ground speed, then straight.
        # Still air: heading = course, airspeed = ground speed.
        if wind is None:
            we = wn = 0.0
            va0 = min(max(gs_now, lim.min_speed), lim.max_speed)
            psi0 = course
            dturn = dpsi[:, None]  # (nh, 1): the same for every speed
            va_t = speeds[:1]  # (1, ns): every row is the same
            rate_speed = va0
        else:
            we, wn = wind.east, wind.north
            ax0, ay0 = own.ve - we, own.vn - wn
            va0 = min(max(math.hypot(ax0, ay0), lim.min_speed), lim.max_speed)
            psi0 = math.atan2(ax0, ay0) if math.hypot(ax0, ay0) > 1e-6 else course
            cax = speeds * np.sin(headings)[:, None] - we
            cay = speeds * np.cos(headings)[:, None] - wn
            psi_t = np.arctan2(cax, cay)
            va_t = np.clip(np.hypot(cax, cay), lim.min_speed, lim.max_speed)
            # The bank-limited rate is g tan(bank) / airspeed; the airspeed here comes from
            # the wind estimate, so take the lower of the rates at air and ground speed.
            rate_speed = max(va0, min(max(gs_now, lim.min_speed), lim.max_speed))
            dturn = np.remainder(psi_t - psi0 + math.pi, 2.0 * math.pi) - math.pi  # (nh, ns)
        omega = p.turn_rate_fraction * lim.max_turn_rate(rate_speed)
        tm = self._mid_times
        # sin and cos of psi0 + sign(dturn) * min(omega t, |dturn|), (nh, ns, K)
        sin_psi, cos_psi = turn_sines(psi0, dturn, omega * tm)
        ramp = p.speed_change_rate * tm
        vk = va0 + np.clip(va_t[..., None] - va0, -ramp, ramp)  # (nh, ns, K)
        dt = p.step_s
        ox = own.x + np.cumsum(sin_psi * vk, axis=-1) * dt
        oy = own.y + np.cumsum(cos_psi * vk, axis=-1) * dt
        if wind is not None:  # carried by the air mass
            ox = ox + we * self._times
            oy = oy + wn * self._times
        t = self._times
        alt_target = own.z if altitude is None else altitude
        oz = own.z + np.clip(alt_target - own.z, -lim.max_sink_rate * t, lim.max_climb_rate * t)

        # Distances to watched peers: (nh, ns, P, K).
        px = pos[:, 0:1] + vel[:, 0:1] * t
        py = pos[:, 1:2] + vel[:, 1:2] * t
        pz = pos[:, 2:3] + vel[:, 2:3] * t
        ddx = ox[:, :, None, :] - px[None, None]
        ddy = oy[:, :, None, :] - py[None, None]
        ddz = oz[None, None, None, :] - pz[None, None]
        d2 = ddx * ddx + ddy * ddy + ddz * ddz  # squared distances
        for j, i in enumerate(watch):  # peers along a known path: clear of every hypothesis
            path = a.paths.get(i)
            if path is not None:  # the nearest hypothesis (sqrt is monotonic: the same one)
                d2[:, :, j, :] = (
                    (ox[:, :, None, :] - path[None, None, :, :, 0]) ** 2
                    + (oy[:, :, None, :] - path[None, None, :, :, 1]) ** 2
                    + (oz[None, None, None, :] - path[None, None, :, :, 2]) ** 2).min(axis=2)
        r_e = (p.emergency_space + margin)[:, None]
        r_p = (p.personal_space + margin)[:, None]
        cost, dmin = penetration_cost(d2, r_e, r_p)  # (nh, ns), (nh, ns, P)

        # Passing side of each candidate w.r.t. each watched peer (reciprocal, see module doc).
        rx = pos[:, 0] - own.x
        ry = pos[:, 1] - own.y
        fvx = (speeds * np.sin(headings)[:, None])[:, :, None] - vel[None, None, :, 0]
        fvy = (speeds * np.cos(headings)[:, None])[:, :, None] - vel[None, None, :, 1]
        cross = rx * fvy - ry * fvx
        scale = np.hypot(rx, ry) * np.hypot(fvx, fvy)
        side = np.where(np.abs(cross) > _SIDE_EPS * scale, -np.sign(cross), 0.0)
        # A peer flying a known curved path (a dead follower's loiter): the side of its
        # velocity now says nothing of the side it will be passed on, and a side committed
        # on it swung the escape between headings 180 deg apart as the loiter turned (its
        # paths already hold the trajectories clear of it): none.
        side[:, :, [j for j, i in enumerate(watch) if i in a.paths]] = 0.0
        colocated = np.hypot(rx, ry) < 1e-3 * (p.emergency_space + margin)

        # Right-of-way rule for converging threats: pass them on the right (each turns right).
        # Reciprocal, so both aircraft of a pair prefer the same, compatible manoeuvre; strong
        # enough to overrule the "turn away and pass behind" instinct that mirrors two
        # aircraft crossing at an angle, weak against any real penetration.
        rng = np.maximum(np.hypot(rx, ry), 1e-9)
        closing = -(rx * (vel[:, 0] - own.ve) + ry * (vel[:, 1] - own.vn)) / rng
        converging = is_threat & (closing > _CLOSING_SPEED)
        cost = cost + _W_RIGHT * ((side < 0) & converging).sum(axis=-1)
        for j, pid in enumerate(wids):
            if colocated[j] and is_threat[j]:
                # No side defined: split by id, lower id turns right, higher id left.
                want = 1.0 if self.own_id < pid else -1.0
                cost = cost + _W_TIE * (np.sign(dpsi) != want)[:, None]
            committed = self._sides.get(pid)
            if committed is not None:
                cost = cost + _W_COMMIT * (side[:, :, j] == -committed.value)

        cost = (
            cost
            + _W_HEADING
            * ((np.array([wrap_pi(h - pref_heading) for h in heads]) / math.pi) ** 2)[:, None]
        )
        cost = (
            cost + _W_SPEED * ((speeds - pref_h[:, None]) / np.maximum(hi - lo, 1e-9)[:, None]) ** 2
        )
        if self._last_heading is not None and now - self._last_time <= 1.0:
            last = self._last_heading
            cost = (
                cost
                + _W_PREVIOUS
                * ((np.array([wrap_pi(h - last) for h in heads]) / math.pi) ** 2)[:, None]
            )

        ih, js = np.unravel_index(int(np.argmin(cost)), cost.shape)
        heading = wrap_2pi(float(headings[ih]))
        speed = float(speeds[ih, js])
        separation = float(dmin[ih, js].min()) if dmin.shape[-1] else math.inf

        # Record the passing side for every threat; count switches.
        chosen_side = side[ih, js]
        for j in threat_idx:
            pid = a.ids[j]
            jj = watch.index(j)
            s = int(chosen_side[jj])
            if s == 0:
                continue
            old = self._sides.get(pid)
            if old is not None and old.value != s:
                self.counters["side_switches"] += 1
            self._sides[pid] = _Commit(s, now + p.commit_s)
        self._last_heading = heading
        self._last_time = now

        first = a.threats[0]
        jfirst = wids.index(first.peer_id)
        s_first = int(chosen_side[jfirst])
        if colocated[jfirst] or watch[jfirst] in a.paths:
            turn = float(dpsi[ih])
            label = "turn-right" if turn > 0 else "turn-left" if turn < 0 else "hold"
        else:
            label = {1: "pass-right", -1: "pass-left", 0: "hold"}[s_first]
        if direction:
            label += "+climb" if direction > 0 else "+descend"
        reason = (
            f"{worst.value}: peer {first.peer_id} at {first.distance:.1f} m, "
            f"cpa {first.dcpa:.1f} m in {first.tcpa:.1f} s; {label}"
        )
        proposal = Proposal(
            source=Module.COLLISION_AVOIDANCE,
            heading=heading,
            altitude=altitude,
            speed=speed,
            urgency=URGENCY[worst],
            mode=Mode.COLLISION_AVOIDANCE,
            reason=reason,
        )
        return AvoidanceOutput(proposal, tuple(a.threats), worst, label, separation)
