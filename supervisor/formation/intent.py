"""A leader's announced intent: what it commands now and its next turn, and whether to believe it.

A follower that learns of a turn only from the leader's reported course is one link delay
and a filter late. A leader that *says* what it is about to do (``SUP_OwnIntent``: the
heading rate and airspeed commanded now, and the next turn's start, rate, direction and end
heading, all with the time of validity of its state) lets the follower dead-reckon it along
the announced path instead of a straight line or a constant turn.

This module is pure computation:

* :class:`Intent` and :class:`AnnouncedTurn` (SI, supervisor time), their CAN values
  (:func:`intent_values`, :func:`intent_from_values`);
* :func:`fly_announced`: a state projected along an announced path. The path is the
  *command*; the aircraft's heading follows it with a first-order lag ``lag_s`` (its
  autopilot's heading loop: bank proportional to the heading error), so it rolls into the
  announced turn gradually and ends it ``lag_s`` late;
* :class:`IntentTracker`: per peer, pairs each trusted state with the intent of the same
  time of validity, keeps the start of a turn announced before it got under way, checks
  every new state against what the intent of a few seconds before predicted, and
  distrusts a peer that did not do what it announced for ``distrust_s`` (a counter and one
  log line). :meth:`IntentTracker.path` answers only with a fresh, consistent pair;
  otherwise the caller falls back to what the states alone tell it.

Rates and headings are of the *air* heading (what a banked turn turns steadily); in still
air that is the ground course. The receiver flies the path in its wind estimate
(:func:`supervisor.wind.predict_in_wind`), as the predictive controller does.
"""

from __future__ import annotations

import logging
import math
from collections import Counter, deque
from dataclasses import dataclass, replace

from supervisor.logs import RateLimitedLogger
from supervisor.model import LocalState, wrap_2pi, wrap_pi
from supervisor.wind import Wind, air_heading, predict_in_wind

log = logging.getLogger("supervisor.formation.intent")

#: What the frame can carry (can_dbc/README.md): a turn further ahead or faster is not sent.
MAX_TURN_IN_S = 15.75
MAX_TURN_RATE = math.radians(15.75)
MAX_CMD_RATE = math.radians(31.75)
#: A turn "under way" whose end heading is this close behind the state has ended (overshoot).
_OVERSHOOT = math.radians(10.0)
#: A flown turn whose heading is this close to its end has settled (whatever the lag).
_SETTLED = math.radians(0.5)


@dataclass(frozen=True, slots=True)
class AnnouncedTurn:
    """A turn: commanded from ``t_start`` (supervisor time, s) at ``rate`` (rad/s, + right)
    until the heading is ``heading`` (rad, true)."""

    t_start: float
    rate: float
    heading: float


@dataclass(frozen=True, slots=True)
class Intent:
    """What an aircraft commands at its state's time of validity ``t`` (s): heading rate
    ``cmd_rate`` (rad/s, + right) and airspeed ``cmd_speed`` (m/s), and its next (or
    current) turn, None when it announces none."""

    t: float
    cmd_rate: float
    cmd_speed: float
    turn: AnnouncedTurn | None


def intent_values(intent: Intent, tov_ms: int) -> dict[str, float]:
    """``SUP_OwnIntent`` values for ``intent`` stamped with its state's time of validity
    ``tov_ms`` (GPS ms, the value sent in ``SUP_OwnMotion``). A turn the frame cannot carry
    (more than ``MAX_TURN_IN_S`` ahead, faster than ``MAX_TURN_RATE``) is not announced."""
    turn = intent.turn
    turn_in = 0.0 if turn is None else max(turn.t_start - intent.t, 0.0)
    sendable = (turn is not None and turn_in <= MAX_TURN_IN_S
                and 0.125 <= math.degrees(abs(turn.rate)) <= 15.75)
    return {
        "TurnRight": 1 if sendable and turn is not None and turn.rate > 0.0 else 0,
        "TurnIn": round(turn_in * 4.0) / 4.0 if sendable else 0.0,
        "TurnRate": round(math.degrees(abs(turn.rate)) * 4.0) / 4.0
        if sendable and turn is not None else 0.0,
        "TimeOfValidity": tov_ms % 65536,
        "CmdTurnRate": max(min(round(math.degrees(intent.cmd_rate) * 4.0) / 4.0, 31.75),
                           -32.0),
        "CmdSpeed": max(min(intent.cmd_speed, 41.5), 10.0),
        "TurnHeading": (round(math.degrees(wrap_2pi(turn.heading)) / 0.703125) % 512)
        * 0.703125 if sendable and turn is not None else 0.0,
    }


def intent_from_values(values: dict[str, float], t_valid: float) -> Intent:
    """The :class:`Intent` in decoded ``SUP_OwnIntent``/``RADIO_PeerIntent`` values whose
    time of validity is ``t_valid`` (supervisor time, s: the caller unwraps it)."""
    rate = math.radians(values["TurnRate"])
    turn = None
    if rate > 0.0:
        sign = 1.0 if int(values["TurnRight"]) else -1.0
        turn = AnnouncedTurn(t_valid + values["TurnIn"], sign * rate,
                             wrap_2pi(math.radians(values["TurnHeading"])))
    return Intent(t_valid, math.radians(values["CmdTurnRate"]), values["CmdSpeed"], turn)


def _heading(s: LocalState, wind: Wind | None) -> float:
    return air_heading(s, wind)[1] if wind is not None else s.course


def _fly(s: LocalState, rate: float, wind: Wind | None, t: float) -> LocalState:
    if t <= s.t:
        return s
    if wind is not None:
        return predict_in_wind(s, rate, wind, t)
    return replace(s, turn_rate=rate).predict(t)


#: A state and an intent this close in time (s) are of the same time of validity (both
#: carry it in whole milliseconds).
_SAME_TOV_S = 0.005

#: Integration step (s) of a lagged turn along the announced path.
_STEP_S = 0.25


@dataclass(frozen=True, slots=True)
class _Lagged:
    """An announced turn as the aircraft's heading flies it: a first-order lag (time
    constant ``tau``) behind a command that turns at ``rate`` from ``t0`` (lag error ``e0``
    then) until ``t_end``, then holds. ``e`` is the command minus the heading (rad)."""

    t0: float
    e0: float
    t_end: float
    rate: float
    tau: float

    def error(self, t: float) -> float:
        w, tau = self.rate, self.tau
        if t <= self.t0:
            return self.e0
        te = max(min(t, self.t_end), self.t0)
        e = w * tau + (self.e0 - w * tau) * math.exp(-(te - self.t0) / tau)
        if t > self.t_end:
            e *= math.exp(-(t - self.t_end) / tau)
        return e

    def heading_rate(self, t: float) -> float:
        return self.error(t) / self.tau

    def turned(self, a: float, b: float) -> float:
        """How far (rad, signed) the heading turns from ``a`` to ``b`` (both >= t0)."""
        te = self.t_end
        return self.rate * (min(b, te) - min(a, te)) - (self.error(b) - self.error(a))


def _lagged_turn(s: LocalState, intent: Intent, wind: Wind | None,
                 lag_s: float) -> _Lagged | None:
    """The announced turn as the aircraft at ``s`` (valid at ``intent.t``) will fly it."""
    turn = intent.turn
    if turn is None:
        return None
    tau = max(lag_s, 1e-3)
    w, sign = turn.rate, math.copysign(1.0, turn.rate)
    psi = _heading(s, wind)
    if s.t < turn.t_start:  # straight until the command starts turning
        delta = ((turn.heading - psi) * sign) % (2.0 * math.pi)
        return _Lagged(turn.t_start, 0.0, turn.t_start + delta / abs(w), w, tau)
    # under way: the lag built up since the command started (settled from straight)
    e = w * tau * (1.0 - math.exp(-(s.t - turn.t_start) / tau))
    delta = ((turn.heading - (psi + e)) * sign) % (2.0 * math.pi)
    if delta > 2.0 * math.pi - _OVERSHOOT - abs(e):  # the command has reached its end
        rest = wrap_pi(turn.heading - psi)
        return _Lagged(s.t, rest, s.t, w, tau)
    return _Lagged(s.t, e, s.t + delta / abs(w), w, tau)


def fly_announced(s: LocalState, intent: Intent, t: float, wind: Wind | None,
                  lag_s: float) -> LocalState:
    """``s`` (valid at ``intent.t``) flown along the announced path to ``t``: straight until
    the announced turn's command starts, its heading then following the command (turning
    at the announced rate until the end heading, then holding) a first-order lag of
    ``lag_s`` behind (a heading hold's bank proportional to its error does that), then
    straight. No turn announced: straight on. The result's ``turn_rate`` is the ground
    course's at ``t``."""
    lag = _lagged_turn(s, intent, wind, lag_s)
    cur = replace(s, turn_rate=0.0)
    if lag is None or t <= lag.t0:
        return _fly(cur, 0.0, wind, t) if t > s.t else cur
    cur = _fly(cur, 0.0, wind, lag.t0)
    settled = lag.t_end + 6.0 * lag.tau  # the lag has died out: straight from here
    rate = 0.0
    while cur.t < t - 1e-9:
        if cur.t >= settled:
            rate = 0.0
            cur = _fly(replace(cur, turn_rate=0.0), 0.0, wind, t)
            break
        nxt = min(t, cur.t + _STEP_S)
        rate = lag.turned(cur.t, nxt) / (nxt - cur.t)  # the heading exact at each step
        cur = _fly(cur, rate, wind, nxt)
    if wind is None:
        return replace(cur, turn_rate=lag.heading_rate(t) if t < settled else 0.0)
    return cur


def within(announced: LocalState, reported: LocalState, max_offset_m: float) -> LocalState:
    """``announced`` (a state along an announced path) moved toward ``reported`` (the
    same time's estimate from the reports alone) so that it is at most ``max_offset_m``
    from it, course and turn rate moved by the same fraction: an intent may say *when* and
    *which way* the sender turns before the reports show it, never put it anywhere the
    reports do not nearly agree with. A lie (a turn announced one way, flown the other)
    misleads the follower by at most that much until it is caught."""
    d = math.hypot(announced.x - reported.x, announced.y - reported.y)
    if d <= max_offset_m:
        return announced
    f = max_offset_m / d
    return replace(
        announced,
        x=reported.x + f * (announced.x - reported.x),
        y=reported.y + f * (announced.y - reported.y),
        course=wrap_2pi(reported.course + f * wrap_pi(announced.course - reported.course)),
        turn_rate=reported.turn_rate + f * (announced.turn_rate - reported.turn_rate),
        ground_speed=reported.ground_speed + f * (announced.ground_speed
                                                  - reported.ground_speed),
    )


@dataclass(frozen=True, slots=True)
class IntentParams:
    """When an intent is believed (SI: s, rad, m).

    ``lag_s``: the time constant of the sender's heading behind its command (its
    autopilot's heading loop; a formation flies one airframe, so the supervisor takes its
    own ``heading_lead_s``).
    ``fresh_s``: a state-and-intent pair older than this is not used. ``check_after_s`` /
    ``check_before_s``: each new state is compared with the path of the pair from this many
    seconds before it (the oldest in the window); the path must be within ``course_tol`` of
    its course and ``position_tol`` plus ``position_tol_per_s`` per second of prediction of
    its position; once an announced turn should show (``lag_s`` after its start) the
    state's air heading, over the window since that pair, must not have turned the other
    way by more than ``wrong_way_rate`` times its length, nor, ``check_after_s`` later and
    before the turn's end, by less than ``min_rate_fraction`` of what the announced path
    turns over the same window (once that is at least ``min_check_turn``). ``distrust_s``:
    how long a sender that contradicted its intent is not believed. ``use_before_s``,
    ``settle_lags``: a path is handed out only from this long before its turn starts until
    ``settle_lags`` lags after its command ended: straight on, the states alone are as good
    (their filtered turn rate follows the small wobbles a straight path has not).
    ``withdrawn_s``: states that keep coming without their intent for this long mean the
    sender has withdrawn what it announced (a leader stops announcing while its supervisor
    steers it off its plan or route: collision avoidance, a hold); what it announced before
    is dropped, and it is checked again before it is believed; for ``check_before_s`` and
    ``settle_lags`` lags after it announces again, a check that fails only restarts the
    checking (its aircraft may still be settling back onto what it announces: an autopilot
    slewing back to its plan turns the other way for a few seconds), it is not distrusted.
    ``noise_gate``, ``noise_cap``, ``noise_alpha``: turbulence swings a sender's course
    (and so the heading the receiver infers from it) by degrees either way over the
    seconds of a check. Every angle check is widened by ``noise_gate`` times the RMS
    difference between the sender's course and the straight paths it flew as announced (a
    running mean over about ``1 / noise_alpha`` checks, each difference counted up to
    ``noise_cap``; learnt in straight flight only, so a liar's divergence in a turn does
    not widen its own gate), the way an EKF's innovation gate is set in standard
    deviations of its innovations. In calm air the RMS is a fraction of a degree.
    """

    lag_s: float = 1.0
    fresh_s: float = 6.0
    check_after_s: float = 1.5
    check_before_s: float = 4.0
    course_tol: float = math.radians(12.0)
    position_tol: float = 8.0
    position_tol_per_s: float = 2.0
    distrust_s: float = 60.0
    wrong_way_rate: float = math.radians(1.0)
    min_rate_fraction: float = 0.2
    min_check_turn: float = math.radians(4.0)
    use_before_s: float = 2.0
    settle_lags: float = 1.5
    withdrawn_s: float = 0.5
    noise_gate: float = 2.0
    noise_cap: float = math.radians(6.0)
    noise_alpha: float = 0.02


@dataclass(slots=True)
class _Peer:
    pairs: deque[tuple[LocalState, Intent]]
    intent: Intent | None = None
    distrust_until: float = -math.inf
    verified: bool = False  # a check passed since the start or the last contradiction
    last_t: float = -math.inf  # the last state observed
    unannounced_since: float = math.nan  # first of the latest run of states without intent
    settled: float = math.nan  # start time of the last announced turn found settled
    noise2: float = 0.0  # mean square of the course's difference from honest paths (rad²)
    lenient_until: float = -math.inf  # till then a failed check only restarts the checks


@dataclass(frozen=True, slots=True)
class AnnouncedPath:
    """A trusted state with the intent of its time of validity: :meth:`state_at` flies it."""

    state: LocalState
    intent: Intent
    lag_s: float

    def state_at(self, t: float, wind: Wind | None) -> LocalState:
        """The sender at ``t`` along its announced path (:func:`fly_announced`)."""
        return fly_announced(self.state, self.intent, t, wind, self.lag_s)


class IntentTracker:
    """Pairs peers' states with their intents and decides whether they are to be believed.

    Call :meth:`intent` with each decoded intent, :meth:`observe` with each peer's latest
    trusted state (every tick; repeats are ignored), then :meth:`path` for a fresh,
    consistent announced path or None. ``counters``: ``intent_pairs`` (states with their
    intent), ``intent_contradicted`` (a sender did not do what it announced: distrusted),
    ``intent_unmatched`` (a state whose intent never came: fallback, not checked),
    ``intent_withdrawn`` (states without intent for ``withdrawn_s``: its earlier intent
    dropped), ``intent_unsettled`` (a check failed while settling after a withdrawal).
    """

    def __init__(self, params: IntentParams | None = None) -> None:
        self.params = params or IntentParams()
        self.counters: Counter[str] = Counter()
        self._peers: dict[int, _Peer] = {}
        self._limited = RateLimitedLogger(log, interval_s=30.0)
        self._wind: Wind | None = None  # the last observe()'s, for path()'s settle test

    def _peer(self, peer_id: int) -> _Peer:
        p = self._peers.get(peer_id)
        if p is None:
            p = self._peers[peer_id] = _Peer(deque(maxlen=64))
        return p

    def intent(self, peer_id: int, intent: Intent) -> None:
        """A decoded intent of ``peer_id`` (its ``t`` the time of validity it carries)."""
        p = self._peer(peer_id)
        prev = p.intent
        turn = intent.turn
        # a turn announced ahead and now under way: keep when it was announced to start
        if (turn is not None and prev is not None and prev.turn is not None
                and turn.t_start >= intent.t - 0.01 and prev.turn.t_start < turn.t_start
                and _same_turn(prev.turn, turn)):
            intent = replace(intent, turn=replace(turn, t_start=prev.turn.t_start))
        p.intent = intent

    def observe(self, peer_id: int, state: LocalState, now: float,
                wind: Wind | None = None) -> None:
        """``state``: the peer's latest trusted state. Checks it against the path of the
        pair from ``check_after_s``..``check_before_s`` before it, then pairs it with the
        intent of its time of validity, if that has come (a state without one is not
        checked: ``withdrawn_s``)."""
        p, q = self._peer(peer_id), self.params
        self._wind = wind
        if state.t <= p.last_t + 1e-6:
            return
        p.last_t = state.t
        intent = p.intent
        if intent is not None and intent.t < state.t - _SAME_TOV_S:
            # No intent of this state's time: lost, or the sender announces nothing now. A
            # state it made no claim for is not held against what it claimed before (a
            # leader steered off its plan by its collision avoidance stops announcing);
            # kept up for ``withdrawn_s``, what it announced before is dropped.
            self.counters["intent_unmatched"] += 1
            if math.isnan(p.unannounced_since):
                p.unannounced_since = state.t
            if state.t - p.unannounced_since >= q.withdrawn_s - 1e-6 and p.pairs:
                p.pairs.clear()
                p.verified = False
                p.lenient_until = math.inf  # set when it announces again (below)
                self.counters["intent_withdrawn"] += 1
            return
        p.unannounced_since = math.nan
        # the oldest pair in the window predicts furthest: the strictest check
        ref = next((pr for pr in p.pairs
                    if q.check_after_s <= state.t - pr[0].t <= q.check_before_s), None)
        if ref is not None and now >= p.distrust_until:
            # (noise2 is a mean of squares each capped at noise_cap: its root is too)
            why, dc = self._contradiction(ref, state, wind, math.sqrt(p.noise2))
            p.verified = why is None
            if why is None:
                if _straight(ref[1].turn, state.t, p.settled):
                    # the course's scatter about an honest straight path: its gust noise
                    # (not learnt in turns, where a liar's divergence would widen the gate)
                    p.noise2 += q.noise_alpha * (min(dc, q.noise_cap) ** 2 - p.noise2)
            elif state.t < p.lenient_until:
                # announcing again after a withdrawal, before its aircraft has settled back
                # on what it announces (an autopilot slewing back to its plan): not believed
                # until a check passes, not distrusted
                p.pairs.clear()
                self.counters["intent_unsettled"] += 1
            else:
                p.distrust_until = now + q.distrust_s
                p.pairs.clear()
                self.counters["intent_contradicted"] += 1
                self._limited.warning(("contradicted", peer_id), "peer %d did not fly what it "
                                      "announced (%s): its intent is not used for %.0f s",
                                      peer_id, why, q.distrust_s, now=now)
        if intent is not None and abs(intent.t - state.t) < _SAME_TOV_S:
            p.pairs.append((state, intent))
            self.counters["intent_pairs"] += 1
            if p.lenient_until == math.inf:  # announcing again after a withdrawal
                p.lenient_until = state.t + q.check_before_s + q.settle_lags * q.lag_s

    def _contradiction(self, ref: tuple[LocalState, Intent], state: LocalState,
                       wind: Wind | None, noise: float) -> tuple[str | None, float]:
        """Why ``state`` contradicts the path of ``ref`` (None: it does not), and the
        course's difference from that path (rad). ``noise``: the sender's course scatter
        about its honest paths (rad); ``noise_gate`` times it widens every angle check."""
        q = self.params
        allow = q.noise_gate * noise
        s0, intent = ref
        turn = intent.turn
        seg = _lagged_turn(s0, intent, wind, q.lag_s) if turn is not None else None
        dt = state.t - s0.t
        if turn is not None and seg is not None and dt > 0.0 and \
                state.t > turn.t_start + q.lag_s:
            # The turn should show by now: in its direction, and by a good part of what the
            # announced path turns over the same seconds. Judged on the air heading's change
            # over the whole window (seconds), not the reported instantaneous course rate:
            # in wind the course turns slower downwind than the heading the leader banks
            # for, and turbulence swings the course rate by degrees per second either way.
            sign = math.copysign(1.0, turn.rate)
            a = max(s0.t, seg.t0)
            expected = seg.turned(a, state.t) * sign if state.t > a else 0.0
            measured = wrap_pi(_heading(state, wind) - _heading(s0, wind)) * sign
            if measured < -q.wrong_way_rate * dt - allow and expected > q.wrong_way_rate * dt:
                return (f"turned {'left' if turn.rate > 0 else 'right'} "
                        f"{math.degrees(abs(measured)):.1f} deg in {dt:.1f} s, announced "
                        f"{'right' if turn.rate > 0 else 'left'}"), math.nan
            if state.t < seg.t_end and state.t > turn.t_start + q.lag_s + q.check_after_s \
                    and expected > q.min_check_turn and \
                    measured < q.min_rate_fraction * expected - allow:
                return (f"turned {math.degrees(measured * sign):.1f} deg in {dt:.1f} s, "
                        f"announced {math.degrees(expected * sign):.1f} deg"), math.nan
        pred = fly_announced(s0, intent, state.t, wind, q.lag_s)
        dc = abs(wrap_pi(pred.course - state.course))
        dt = state.t - s0.t
        dp = math.hypot(pred.x - state.x, pred.y - state.y)
        tol = q.position_tol + q.position_tol_per_s * dt
        if dc > q.course_tol + allow:
            return (f"course {math.degrees(state.course):.0f} deg, announced "
                    f"{math.degrees(pred.course):.0f} deg {dt:.1f} s before"), dc
        if dp > tol:
            return f"{dp:.0f} m off the path announced {dt:.1f} s before", dc
        return None, dc

    def distrusted(self, peer_id: int, now: float) -> bool:
        """Whether ``peer_id``'s intent is not believed at ``now`` (it contradicted one)."""
        p = self._peers.get(peer_id)
        return p is not None and now < p.distrust_until

    def path(self, peer_id: int, state: LocalState | None, now: float) -> AnnouncedPath | None:
        """The announced path of ``peer_id`` anchored on ``state`` (its latest trusted one):
        None when it has no intent of that state's time of validity, the pair is older than
        ``fresh_s``, the peer is distrusted, no check has passed yet since it started or
        last contradicted itself (a liar is re-examined before it is believed again), or
        it announces no turn starting within ``use_before_s`` nor one that has not yet
        settled."""
        p = self._peers.get(peer_id)
        if (p is None or state is None or not p.pairs or not p.verified
                or now < p.distrust_until):
            return None
        s, intent = p.pairs[-1]
        q = self.params
        if abs(s.t - state.t) > _SAME_TOV_S or now - s.t > q.fresh_s:
            return None
        if intent.turn is None or intent.turn.t_start > now + q.use_before_s:
            return None  # straight on: nothing the states do not tell as well
        if _settled(intent.turn, p.settled):
            return None  # found settled once: not handed out again (no toggling in gusts)
        lagged = _lagged_turn(s, intent, self._wind, q.lag_s)  # air heading: not the course
        if lagged is not None and (now > lagged.t_end + q.settle_lags * lagged.tau or (
                lagged.t_end <= lagged.t0 and abs(lagged.e0) < max(
                    math.exp(-q.settle_lags) * abs(lagged.rate) * lagged.tau, _SETTLED))):
            p.settled = intent.turn.t_start
            return None  # the turn is flown and settled: straight on again
        return AnnouncedPath(s, intent, q.lag_s)

    def forget(self, peer_id: int) -> None:
        """Drop what is known of ``peer_id`` (a leader change)."""
        self._peers.pop(peer_id, None)


def _settled(turn: AnnouncedTurn, settled: float) -> bool:
    """Whether ``turn`` is the one found flown and settled (``settled``: the start of the
    last such turn)."""
    return abs(turn.t_start - settled) < 0.01


def _straight(turn: AnnouncedTurn | None, b: float, settled: float) -> bool:
    """Whether the announced path up to ``b`` is straight: no turn, a turn not yet begun, or
    one found flown and settled (:func:`_settled`)."""
    return turn is None or b < turn.t_start or _settled(turn, settled)


def _same_turn(a: AnnouncedTurn, b: AnnouncedTurn) -> bool:
    return (a.rate * b.rate > 0.0 and abs(abs(a.rate) - abs(b.rate)) < math.radians(0.3)
            and abs(wrap_pi(a.heading - b.heading)) < math.radians(2.0))
