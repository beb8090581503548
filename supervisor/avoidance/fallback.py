"""Where a peer whose supervisor fell silent is flying: its autopilot's offboard-loss action.

A follower whose supervisor dies stops reporting, but its aircraft flies on: after its
command timeout its own autopilot takes over and does what it is configured to do
(:class:`~supervisor.model.OffboardLoss`, written per drone in the formation file). A
straight-line dead reckoning of its last report is right only for ``continue``; an
autopilot that loiters turns at once, at its bank limit, across the formation's path (the
bench measured a neighbour passing at 19 m, inside personal space, while the straight-line
track was 200 m ahead). This module is the pure prediction; the avoidance module decides
when to believe it (``CollisionAvoidance.offboard_losses``) and flies clear of the whole
predicted path over its horizon, not of a straight line through its present state.

The loiter is flown as the vector-field orbit of Nelson et al. (IEEE T-RO 2007), the
orbit-following law of Beard and McLain's *Small Unmanned Aircraft* (ROSplane) and of the
bench's autopilot (PX4's NPFG and ArduPilot's L1 loiter converge on the circle in much the
same way): the commanded heading is the
circle's tangent turned in by ``atan(k (d - R) / R)`` (``k`` = :data:`FIELD_GAIN`), at the
cruise airspeed, the heading turning at the bank-limited rate and the air mass drifting with
the wind estimate. The circle is about the point where the autopilot let go, so the
aircraft spirals out from its centre on the side of its turn. When the autopilot's heading
hold rolls in is not known, so :class:`OffboardTrack` flies it for each of
:data:`ENTRY_LAGS_S` and the avoidance keeps clear of every one. Measured on the bench
(dead_follower, 17 flights: 5 and 8 m/s of wind from eight sides, several seeds), the
better of the two was within 1-5 m of the truth 3 s after the timeout, 2-14 m at 5 s,
3-20 m at 7 s, 4-30 m at 9 s and 5-54 m at 12 s (a phase error round the circle keeps
growing; :data:`MODEL_ERROR_PER_S` covers the start of it); a straight-line track is 50-80 m
off 5 s into the turn.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from supervisor.avoidance.cpa import FloatArray
from supervisor.model import AircraftLimits, LocalState, OffboardLoss, wrap_2pi

#: Seconds from the command timeout to the loiter entry's roll-in, the hypotheses flown:
#: the command timeout counts from the last command (up to a tick after the last report)
#: and a heading hold takes a second or two to bank. The bench's JSBSim autopilot matched
#: 1.5-2.5 s in nine winds.
ENTRY_LAGS_S = (1.0, 2.5)
#: Gain of the vector field (how steeply the commanded heading turns in towards the circle).
FIELD_GAIN = 2.0
#: A peer silent this long (s) past its autopilot's command timeout is tracked flying its
#: offboard-loss action. With the bench's 1 s timeout that is ten frames of a 5 Hz link in
#: a row: a link losing 30 % of its frames does that about once in 13 hours per peer (a
#: run of ten losses), and then only for a moment, the avoidance more careful than it had
#: to be.
OFFBOARD_LOSS_GRACE_S = 1.0
#: A peer whose last report is this much older (s) than the freshest other peer's is
#: *lagging*: five frames of a 5 Hz link missed in a row, the first sign that its supervisor
#: may have died (``lagging``). Every peer's data carries the link's latency alike, so on a
#: 3 s link a peer heard as recently as the others lags no more than on a 0.1 s one.
LAGGING_S = 1.0
#: Command timeout (s) assumed for a peer whose autopilot the formation file does not
#: describe (no ``offboard_loss`` entry).
_DEFAULT_TIMEOUT_S = OffboardLoss().timeout_s
#: The cap (m) of :func:`reach_deviation`'s margin, which grows both spheres. Measured on the
#: bench's six hardest weather-and-faults flights (runs 2, 4, 10, 62, 110 and 116 of the
#: shipped campaign), the closest approach after the join: with 40 m 15.8-40.4 m; without
#: the margin 10.6-40.4 m; uncapped 9.9-31.7 m (every neighbour soon "inside the emergency
#: space" of a point the dead aircraft had long left, and a leader fleeing it turned into
#: its own live follower); uncapped on the personal sphere only 7.4-32.5 m; 25 m let one
#: neighbour come to 0.3 m 18 s into the silence.
UNKNOWN_PLAN_MARGIN_MAX_M = 40.0
#: Integration step of the simulated path (s).
STEP_S = 0.25
#: How fast (m/s since the command timeout) and how far (m) the margin added around a
#: loitering peer's tracks grows: the model's error (above) grows about that fast over the
#: first seconds, when its neighbours are closest. On the bench larger margins (3 m/s up
#: to 25 m, 4 m/s up to 40 m) kept the dead aircraft no farther away and pushed its
#: neighbours out of their slots more often.
MODEL_ERROR_PER_S = 2.0
MODEL_ERROR_MAX_M = 15.0
#: The same margin's cap (m) for ``continue``: the autopilot holds its last *commanded*
#: heading, which the others never heard; the reported course at the last report was a few
#: degrees off it (formation keeping, turbulence), 49 m off after 28 s on the bench, where a
#: follower that rejoined its slot across the dead aircraft's track came to 1.2 m of it
#: (7.0 m before it was tracked at all). With this cap: 36.9-39.3 m in five flights; larger
#: (40 m) pushed the follower behind it 258 m out of its slot in straight flight.
CONTINUE_ERROR_MAX_M = 20.0


class OffboardTrack:
    """The simulated path of one aircraft whose supervisor died right after the report
    ``last``, flying ``loss`` with its heading hold rolling in ``lag`` s after the timeout.

    Pure and incremental: :meth:`advance` integrates the path on to a time in the wind
    given (the wind estimate of the moment, so a wind that is learnt later bends only the
    path not yet flown), :meth:`positions` / :meth:`state` read it back by linear
    interpolation. Until the timeout the aircraft flies its last targets: straight on at
    the reported course and speed. ``limits`` (the own airframe's: a fleet flies one type)
    give the cruise airspeed of the loiter and its bank-limited turn rate.
    """

    def __init__(self, last: LocalState, loss: OffboardLoss, limits: AircraftLimits,
                 lag: float = 0.0) -> None:
        self.last = last
        self.loss = loss
        self.limits = limits
        self.t0 = last.t + loss.timeout_s + lag
        self._ve = last.ground_speed * math.sin(last.course)
        self._vn = last.ground_speed * math.cos(last.course)
        self._centre = (last.x + self._ve * (self.t0 - last.t),
                        last.y + self._vn * (self.t0 - last.t))
        self._psi: float | None = None  # air heading once loitering
        self._t = [self.t0]
        self._x = [self._centre[0]]
        self._y = [self._centre[1]]
        self._e = [self._ve]
        self._n = [self._vn]

    @property
    def loiters(self) -> bool:
        """Whether the action is a loiter (else the path is the straight line on)."""
        return self.loss.action == "loiter"

    def model_margin(self, now: float) -> float:
        """The margin (m) the model's error may have grown to at ``now``: none before the
        timeout, then growing at ``MODEL_ERROR_PER_S`` up to ``MODEL_ERROR_MAX_M`` (a loiter)
        or ``CONTINUE_ERROR_MAX_M`` (``continue``)."""
        since = now - (self.last.t + self.loss.timeout_s)
        cap = MODEL_ERROR_MAX_M if self.loiters else CONTINUE_ERROR_MAX_M
        return min(cap, MODEL_ERROR_PER_S * max(0.0, since))

    def advance(self, t_end: float, wind_east: float = 0.0, wind_north: float = 0.0) -> None:
        """Integrate the loiter on to ``t_end`` in the wind (east, north, m/s) given."""
        if not self.loiters:
            return
        lim = self.limits
        va = lim.cruise_speed
        w = lim.max_turn_rate(va)
        r = max(self.loss.loiter_radius, 1.0)
        sign = 1.0 if self.loss.loiter_direction >= 0 else -1.0
        cx, cy = self._centre
        if self._psi is None:
            self._psi = math.atan2(self._ve - wind_east, self._vn - wind_north)
        psi = self._psi
        t, x, y = self._t[-1], self._x[-1], self._y[-1]
        n = max(0, math.ceil((t_end - t) / STEP_S - 1e-9))
        for _ in range(n):
            dx, dy = x - cx, y - cy
            d = math.hypot(dx, dy)
            bearing = math.atan2(dx, dy) if d > 1.0 else psi - sign * 0.5 * math.pi
            chi = bearing + sign * (0.5 * math.pi + math.atan(FIELD_GAIN * (d - r) / r))
            turn = math.remainder(chi - psi, 2.0 * math.pi)
            psi += max(-w * STEP_S, min(w * STEP_S, turn))
            ve = va * math.sin(psi) + wind_east
            vn = va * math.cos(psi) + wind_north
            x += ve * STEP_S
            y += vn * STEP_S
            t += STEP_S
            self._t.append(t)
            self._x.append(x)
            self._y.append(y)
            self._e.append(ve)
            self._n.append(vn)
        self._psi = psi

    def positions(self, times: FloatArray) -> FloatArray:
        """Positions (east, north, up) at ``times`` (K,) as a (K, 3) array; before the
        timeout, and for ``continue``, on the straight line; past the simulated end, the
        end (call :meth:`advance` first)."""
        times = np.asarray(times, dtype=float)
        last = self.last
        out = np.empty((len(times), 3))
        out[:, 2] = last.z
        straight = times <= self.t0
        if not self.loiters:
            straight[:] = True
        dt = times - last.t
        out[:, 0] = np.where(straight, last.x + self._ve * dt,
                             np.interp(times, self._t, self._x))
        out[:, 1] = np.where(straight, last.y + self._vn * dt,
                             np.interp(times, self._t, self._y))
        return out

    def state(self, now: float) -> LocalState:
        """The state at ``now`` (level, its velocity the simulated one, its turn rate the
        course change over the last step); call :meth:`advance` first."""
        last = self.last
        p = self.positions(np.array([now]))[0]
        if not self.loiters or now <= self.t0:
            return LocalState(float(p[0]), float(p[1]), last.z, last.ground_speed,
                              last.course, 0.0, now)
        ve = float(np.interp(now, self._t, self._e))
        vn = float(np.interp(now, self._t, self._n))
        ve0 = float(np.interp(now - STEP_S, self._t, self._e))
        vn0 = float(np.interp(now - STEP_S, self._t, self._n))
        course = math.atan2(ve, vn)
        rate = math.remainder(course - math.atan2(ve0, vn0), 2.0 * math.pi) / STEP_S
        return LocalState(float(p[0]), float(p[1]), last.z, math.hypot(ve, vn),
                          wrap_2pi(course), 0.0, now, rate)


def _against_freshest_other(ages: Mapping[int, float]) -> list[tuple[int, float, float]]:
    """Each peer of ``ages`` (at least two) with its age and the freshest age among the
    *other* peers: what :func:`fallen_silent` and :func:`lagging` compare, since every age
    carries the link's latency alike."""
    first = second = math.inf  # the two freshest ages
    for a in ages.values():
        if a < first:
            first, second = a, first
        elif a < second:
            second = a
    return [(pid, age, second if age == first else first) for pid, age in ages.items()]


def fallen_silent(ages: Mapping[int, float], losses: Mapping[int, OffboardLoss]
                  ) -> dict[int, float]:
    """The peers whose own supervisor fell silent, each with how long (s) its autopilot has
    been flying on its own: silent for longer than its command timeout plus
    :data:`OFFBOARD_LOSS_GRACE_S` more than the freshest *other* peer. ``ages`` are the ages
    of the peers' last reports (the own aircraft not among them); a peer without an entry
    in ``losses`` (an unknown autopilot) is taken to time out after the default
    :class:`~supervisor.model.OffboardLoss` timeout.

    Ages carry the link's latency alike, and when every peer falls silent at once it is the
    own radio (or a blackout of all of them) and the others fly on in formation: then none
    is returned. With a single peer there is no other to compare with: none either."""
    if len(ages) < 2:
        return {}
    out: dict[int, float] = {}
    for pid, age, fresh in _against_freshest_other(ages):
        loss = losses.get(pid)
        timeout = loss.timeout_s if loss is not None else _DEFAULT_TIMEOUT_S
        on_its_own = age - fresh - timeout
        if on_its_own > OFFBOARD_LOSS_GRACE_S:
            out[pid] = on_its_own
    return out


def lagging(ages: Mapping[int, float], lag_s: float = LAGGING_S) -> frozenset[int]:
    """The peers whose last report is more than ``lag_s`` older than the freshest *other*
    peer's (``ages``: the ages of the peers' last reports, the own aircraft not among them).
    A follower that is not lagging is heard like the rest of the formation, alive and
    giving way; one that is may have just died. With a single peer there is no other to
    compare with, and it is taken as lagging: a pair cannot tell."""
    if len(ages) < 2:
        return frozenset(ages)
    return frozenset(pid for pid, age, fresh in _against_freshest_other(ages)
                     if age - fresh > lag_s)


def reach_deviation(speed: float, turn_rate: float, on_its_own: float) -> float:
    """How far (m) an aircraft flying at ``speed`` (m/s) that may turn either way at up to
    ``turn_rate`` (rad/s) can be from the straight line on, ``on_its_own`` s after it stopped
    holding its last targets: the distance from the straight-line point to the end of the
    tightest turn, ``R (sin θ, 1 - cos θ)`` with ``R = v / ω`` and ``θ = ω t`` (at most a
    half turn). The margin for a silent peer whose autopilot flies a plan nobody else knows
    (``own_plan``, or no ``offboard_loss`` entry at all): on the bench such an aircraft
    turned onto its next leg 4 s after its supervisor died and came to 3.9 m of its
    neighbour, which was keeping clear of the straight line with the 1.5 m/s age margin.
    At most :data:`UNKNOWN_PLAN_MARGIN_MAX_M`."""
    t = max(0.0, on_its_own)
    v = max(0.0, speed)
    if t == 0.0 or v == 0.0:
        return 0.0
    if turn_rate <= 1e-9:
        return 0.0
    r = v / turn_rate
    theta = min(turn_rate * t, math.pi)
    return min(UNKNOWN_PLAN_MARGIN_MAX_M,
               math.hypot(v * t - r * math.sin(theta), r * (1.0 - math.cos(theta))))


def offboard_tracks(last: LocalState, loss: OffboardLoss, limits: AircraftLimits
                    ) -> tuple[OffboardTrack, ...]:
    """The tracks to keep clear of for a peer last heard at ``last`` whose autopilot does
    ``loss``: one per :data:`ENTRY_LAGS_S` for a loiter, one for ``continue``, none for
    ``own_plan`` (a route only that aircraft knows: the straight track stands, its margin
    grown by :func:`reach_deviation`)."""
    if loss.action == "loiter":
        return tuple(OffboardTrack(last, loss, limits, lag) for lag in ENTRY_LAGS_S)
    if loss.action == "continue":
        return (OffboardTrack(last, loss, limits),)
    return ()


@dataclass(frozen=True, slots=True)
class TrackedPeer:
    """A peer tracked flying its offboard-loss action, as :meth:`OffboardTracker.track`
    gives it: ``state`` at ``now`` (of the hypothesis nearest to the own aircraft), ``path``
    its positions at the times asked for, (H, K, 3), one row per hypothesis, and ``margin``
    what the model's error may have grown to (m, on top of the age margin)."""

    state: LocalState
    path: FloatArray
    margin: float


class OffboardTracker:
    """Which silent peers fly their autopilot's offboard-loss action, and where.

    ``losses`` is what each peer's autopilot does (the formation file's ``offboard_loss``).
    A peer is tracked once it has been silent for longer than its command timeout plus
    :data:`OFFBOARD_LOSS_GRACE_S` more than the freshest other peer (ages carry the link's
    latency alike: on a 0.9 s link no peer is ever fresher than the 1 s timeout, and a
    dead follower went untracked into a neighbour at 1.6 m): when every peer is silent at
    once, it is the own radio that failed and the others fly on in formation, so their
    straight tracks stand. ``own_plan`` (a route only that aircraft
    knows) is never tracked. ``started`` counts the silences tracked (a newer report ends
    one). The tracks are kept between calls and integrated on incrementally.
    """

    def __init__(self, limits: AircraftLimits) -> None:
        self.limits = limits
        self.losses: Mapping[int, OffboardLoss] = {}
        self.started = 0
        self._tracks: dict[int, tuple[float, tuple[OffboardTrack, ...]]] = {}

    def reset(self) -> None:
        """Forget the tracks (they are flown again from the reports on the next call)."""
        self._tracks.clear()

    def track(self, own: LocalState, peers: Mapping[int, LocalState], now: float,
              times: FloatArray, wind_east: float = 0.0, wind_north: float = 0.0
              ) -> dict[int, TrackedPeer]:
        """The peers of ``peers`` (their last reports; ``own``'s id must not be among them)
        tracked at ``now``, with their paths at ``times`` (absolute, s) in the wind given."""
        ages = {pid: now - s.t for pid, s in peers.items() if s.is_finite()}
        for pid in [k for k in self._tracks if k not in ages]:
            del self._tracks[pid]
        out: dict[int, TrackedPeer] = {}
        if not self.losses or not len(times):
            return out
        for pid in fallen_silent(ages, self.losses):
            loss = self.losses.get(pid)
            if loss is None:
                continue
            last = peers[pid]
            known = self._tracks.get(pid)
            if known is None or known[0] != last.t:
                tracks = offboard_tracks(last, loss, self.limits)
                if not tracks:
                    continue
                known = self._tracks[pid] = (last.t, tracks)
                self.started += 1
            best: LocalState | None = None
            best_d = math.inf
            rows = []
            for tr in known[1]:
                tr.advance(float(times[-1]), wind_east, wind_north)
                state = tr.state(now)
                d = math.hypot(state.x - own.x, state.y - own.y)
                if d < best_d:
                    best, best_d = state, d
                rows.append(tr.positions(times))
            path = np.stack(rows)
            if best is None or not best.is_finite() or not np.isfinite(path).all():
                continue
            out[pid] = TrackedPeer(best, path, known[1][0].model_margin(now))
        return out
