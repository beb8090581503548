"""The default formation algorithm: dead-reckon the leader, fly to a moving slot.

Per update:

1. *Leader now.* The leader's report is valid at its time ``t`` (GPS time), often seconds
   before ``now``. Its turn rate is estimated from successive courses and their times
   (first-order filtered; a non-zero reported ``turn_rate`` is used as is), and the report
   is projected to ``now`` with the constant turn-rate model of
   :meth:`LocalState.predict` (turning for at most ``turn_extrapolation_s``, then straight:
   nobody turns forever).
2. *Slot and its velocity.* The slot point ``P = L + along*f + cross*r`` rotates with the
   leader, so its velocity is the leader's plus the rotating offset's,
   ``v_P = (V - w*cross) f + (w*along) r``: inside a turn the slot is slower by
   ``(R - cross)/R``, outside faster, and a slot behind swings out (fed forward, not waited
   for).
3. *Heading.* Course of the slot's track, minus a continuous cross-track correction
   ``atan(k*(e_ct + T*de_ct/dt))`` capped at ``max_intercept_angle`` (the rate term, the
   error ``xtrack_lead_s`` ahead, damps the autopilot heading loop's lag), plus the leader's
   turn rate times ``heading_lead_s`` (the autopilot's heading-loop lag; with
   ``heading_lead_speed`` set, scaled with the follower's airspeed, as a bank-from-heading-
   error autopilot's lag is) so the follower rolls with the leader instead of after it.
4. *Speed.* Slot ground speed minus ``speed_gain`` times the along-track error projected
   ``lookahead_s`` ahead with the current closing rate; near the slot (within
   ``near_slot_m``, blended back over as much again) a stiffer ``near_speed_gain`` over a
   shorter ``near_lookahead_s``, which closes the last decimetres an autopilot's speed
   hold leaves after a turn in seconds rather than tens of seconds, while a follower far
   from its slot (joining, rejoining, escaping) closes as gently as before. Limited so the
   turn stays within the bank limit (``V <= g tan(bank_max)/w``) and to the ground speeds
   the airspeed range gives on that course in the wind estimate
   (:func:`supervisor.wind.ground_speed_bounds`): a
   ground speed clamped to the *airspeed* range holds a follower 8 m/s short of its slot
   in an 8 m/s tailwind and makes it overrun into a headwind.
5. *From afar* (farther than ``join_distance`` behind): blend toward a pursuit of the
   slot's intercept point at the fastest ground speed on that course (thesis §4.3: head for
   the leader faster than it).
6. *Altitude.* Leader altitude extrapolated with its (limited) vertical speed, plus the slot
   offset, plus ``altitude_lead_s`` of the climb to cancel the autopilot's lag. Away from
   the slot (not in maintain mode, horizontally farther than the slot's ``join_merge``) the
   follower flies its join layer (:mod:`supervisor.formation.joinlayer`), blended out
   between twice the merge distance and the merge distance: a follower rejoining across
   the formation passes above its neighbours (``join_layers``, on by default).
7. *Data age.* ``margin = margin_gain * V_leader * age`` grows with age and lowers the
   intercept angle, the extra closing speed and the urgency; after ``stale_after_s`` the
   output is flagged stale (still dead-reckoned, urgency halved); after ``lost_after_s``
   the proposal has no targets so the rule engine's failsafe takes over.

Modes: maintain within ``max(maintain_tolerance, maintain_fraction*|slot|)`` of the slot,
left again only beyond ``maintain_hysteresis`` times that; synchronization otherwise;
unattended without a usable leader.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque
from dataclasses import dataclass, replace
from itertools import islice

from supervisor.formation.base import (
    FormationController,
    FormationOutput,
    clamp,
    leader_frame,
    no_targets,
    require,
    slot_errors,
    slot_is_finite,
)
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.intent import AnnouncedPath, within
from supervisor.formation.joinlayer import layer_altitude, layer_band
from supervisor.model import (
    AircraftLimits,
    G,
    LocalState,
    Mode,
    Module,
    Proposal,
    wrap_2pi,
    wrap_pi,
)
from supervisor.wind import Wind, air_heading, ground_speed_bounds, predict_in_wind


@dataclass(frozen=True, slots=True)
class PredictiveParams:
    """Tuning of the predictive algorithm (SI: m, s, rad).

    The two ``*_lead_s`` values should match the autopilot's heading- and altitude-loop time
    constants; the rest are guidance gains and data-age policy.
    """

    lookahead_s: float = 3.0
    xtrack_gain: float = 0.03
    xtrack_lead_s: float = 1.5
    max_intercept_angle: float = math.radians(45.0)
    speed_gain: float = 0.3
    near_speed_gain: float = 0.7
    near_lookahead_s: float = 1.5
    near_slot_m: float = 3.0
    heading_lead_s: float = 1.0
    heading_lead_speed: float = 0.0
    altitude_lead_s: float = 2.0
    turn_rate_tau_s: float = 0.2
    turn_extrapolation_s: float = 5.0
    intent_lead_s: float = 0.5
    gust_dead_reckoning: bool = True
    join_layers: bool = True
    intent_max_offset_m: float = 3.0
    stale_after_s: float = 2.0
    lost_after_s: float = 10.0
    join_distance: float = 150.0
    maintain_tolerance: float = 5.0
    maintain_fraction: float = 0.15
    maintain_hysteresis: float = 1.5
    margin_gain: float = 0.1
    margin_ref: float = 10.0
    urgency: float = 0.5

    def __post_init__(self) -> None:
        for name in ("lookahead_s", "xtrack_gain", "speed_gain", "near_speed_gain",
                     "stale_after_s",
                     "intent_max_offset_m",
                     "lost_after_s", "join_distance", "maintain_tolerance", "margin_ref"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, f"{name} {v!r} must be > 0")
        for name in ("heading_lead_s", "altitude_lead_s", "turn_rate_tau_s", "xtrack_lead_s",
                     "intent_lead_s", "heading_lead_speed", "near_slot_m",
                     "near_lookahead_s",
                     "turn_extrapolation_s", "maintain_fraction", "margin_gain"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, f"{name} {v!r} must be >= 0")
        require(0.0 < self.max_intercept_angle <= math.pi / 2,
                f"max_intercept_angle {self.max_intercept_angle!r} rad is not in (0, 90 deg]")
        require(self.maintain_hysteresis >= 1.0,
                f"maintain_hysteresis {self.maintain_hysteresis!r} must be >= 1")
        require(self.lost_after_s > self.stale_after_s,
                f"lost_after_s {self.lost_after_s!r} must exceed stale_after_s "
                f"{self.stale_after_s!r}")
        require(0.0 <= self.urgency <= 1.0, f"urgency {self.urgency!r} is not in [0, 1]")


class PredictiveController(FormationController):
    """Dead-reckoned leader, rotating slot, cross-track and look-ahead speed guidance."""

    name = "predictive"
    uses_intent = True

    def __init__(self, limits: AircraftLimits, params: PredictiveParams | None = None) -> None:
        super().__init__(limits)
        self.params = params or PredictiveParams()
        self._last: LocalState | None = None
        self._turn_rate = 0.0
        self._wind: Wind | None = None
        #: the gust this aircraft met, (time, east, north), over the last lost_after_s
        self._gusts: deque[tuple[float, float, float]] = deque()
        self._mode = Mode.UNATTENDED
        self._path: AnnouncedPath | None = None
        self._band: tuple[float, float] = (-math.inf, math.inf)

    def set_altitude_band(self, low: float | None, high: float | None) -> None:
        """The join layer stays a margin inside these (None: no limit; ``layer_band``)."""
        self._band = layer_band(low, high)

    @property
    def flies_join_layers(self) -> bool:
        return self.params.join_layers

    @property
    def altitude_band(self) -> tuple[float, float]:
        """Where the join layer may go (local ``z``, m): ``set_altitude_band``'s limits less
        the margin, ``-inf``/``inf`` where there is none."""
        return self._band

    @property
    def flies_in_air_mass(self) -> bool:
        return self.params.gust_dead_reckoning

    def reset(self) -> None:
        self._last = None
        self._turn_rate = 0.0
        self._wind = None
        self._gusts.clear()
        self._mode = Mode.UNATTENDED
        self._path = None

    # ------------------------------------------------------------------ intent hook

    def set_intent(self, path: AnnouncedPath | None) -> None:
        """The leader's announced path for the next update (None: none believed)."""
        self._path = path

    def _announced(self) -> AnnouncedPath | None:
        """The announced path if it is anchored on the report the estimate is built on."""
        path, last = self._path, self._last
        if path is None or last is None or abs(path.state.t - last.t) > 0.005:
            return None
        return path

    def _rate_ahead(self, lead: LocalState, w: float, now: float) -> float:
        """The leader's course rate to feed forward: with an announced path its mean over
        the next ``intent_lead_s`` (the roll-in the heading lead does not cover: the
        follower banks as the leader will), else the rate now."""
        path, lag = self._announced(), self.params.intent_lead_s
        if path is None or lag <= 0.0:
            return w
        here = path.state_at(now, self._wind)
        if math.hypot(here.x - lead.x, here.y - lead.y) > 0.5:
            return w  # the path was held to the reports: its rate ahead is not believed
        ahead = path.state_at(now + lag, self._wind)
        r = wrap_pi(ahead.course - here.course) / lag
        # the roll-in is anticipated, the roll-out not: the leader's heading settles onto
        # its new course a lag behind its command, which the follower's own heading lead
        # already allows for (rolling out early leaves it off its slot, slowly recovered)
        return r if abs(r) >= abs(w) or r * w < 0.0 else w

    @property
    def turn_rate_estimate(self) -> float:
        """The leader's filtered turn rate (rad/s, positive clockwise): of its air heading
        when a wind estimate is known, of its ground course otherwise."""
        return self._turn_rate

    # ------------------------------------------------------------------ leader estimate

    def _heading(self, s: LocalState) -> float:
        """What the leader steers: its air heading in the wind estimate, else its course."""
        return air_heading(s, self._wind)[1] if self._wind is not None else s.course

    def _ingest(self, leader: LocalState, wind: Wind | None) -> None:
        """Update the turn-rate estimate with a newer report; older or equal ones are kept out.

        With a wind estimate the rate is that of the leader's air heading (a banked turn
        turns it steadily; its ground course turns faster into the wind and slower
        downwind), and the leader is dead-reckoned in the air mass
        (:func:`supervisor.wind.predict_in_wind`)."""
        last = self._last
        if (wind is None) != (self._wind is None):
            last = None  # the rate changes meaning: start the filter again
        self._wind = wind
        if last is not None and leader.t <= last.t:
            return
        cap = 1.5 * self.limits.max_turn_rate(leader.ground_speed)
        if last is None:
            self._turn_rate = clamp(leader.turn_rate if wind is None else 0.0, -cap, cap)
        else:
            dt = leader.t - last.t
            # a reported rate is the ground course's: usable as is only in still air
            raw = (leader.turn_rate if leader.turn_rate != 0.0 and wind is None
                   else wrap_pi(self._heading(leader) - self._heading(last)) / dt)
            raw = clamp(raw, -cap, cap)
            if dt > self.params.stale_after_s:  # a gap: the old filter state means nothing
                self._turn_rate = raw
            else:
                alpha = dt / (self.params.turn_rate_tau_s + dt)
                self._turn_rate += alpha * (raw - self._turn_rate)
        self._last = leader

    def leader_now(self, now: float) -> tuple[LocalState, float]:
        """The leader projected to ``now`` and the ground turn rate it has then."""
        assert self._last is not None
        p, lim = self.params, self.limits
        last = self._last  # dataclasses.replace(turn_rate=, vertical_speed=), inlined
        base = type(last)(last.x, last.y, last.z, last.ground_speed, last.course,
                          clamp(last.vertical_speed, -lim.max_sink_rate, lim.max_climb_rate),
                          last.t, self._turn_rate)
        wind = self._wind
        def fly(s: LocalState, rate: float, t: float) -> LocalState:
            if wind is not None:  # in the air mass: the rate is the air heading's
                return predict_in_wind(s, rate, wind, t)
            return replace(s, turn_rate=rate).predict(t)

        if now - base.t <= p.turn_extrapolation_s:
            s = fly(base, self._turn_rate, now)
        else:
            s = fly(fly(base, self._turn_rate, base.t + p.turn_extrapolation_s), 0.0, now)
        path = self._announced()
        if path is not None:  # fresh, consistent intent: along the announced path, but
            # never further than intent_max_offset_m from what the reports say
            s = within(replace(path.state_at(now, wind), vertical_speed=base.vertical_speed),
                       s, p.intent_max_offset_m)
        if p.gust_dead_reckoning:
            s = self._with_gust(s, base.t, now)
        return s, s.turn_rate

    def _record_gust(self, now: float, wind: Wind | None) -> None:
        gusts = self._gusts
        if wind is None or not (math.isfinite(wind.gust_east) and math.isfinite(wind.gust_north)):
            gusts.clear()  # no estimate: no gust history to trust
            return
        if gusts and now <= gusts[-1][0]:
            return
        gusts.append((now, wind.gust_east, wind.gust_north))
        while gusts and gusts[0][0] < now - self.params.lost_after_s:
            gusts.popleft()

    def _with_gust(self, s: LocalState, t_report: float, now: float) -> LocalState:
        """``s`` (the leader dead-reckoned from its report at ``t_report`` with the ground
        velocity it reported) moved with the gust this aircraft met since: the leader flies
        in the same air, and a gust that came after its report is in no report yet. The
        velocity gains the gust's change since the report, the position its integral.
        Without a gust history covering the report time, ``s`` as it is."""
        gusts = self._gusts
        if len(gusts) < 2 or not gusts[0][0] <= t_report < now:
            return s
        i = bisect_right(gusts, t_report, key=lambda g: g[0])  # [i-1] <= t_report < [i]
        t0, e0, n0 = gusts[i - 1]
        t1, e1, n1 = gusts[i] if i < len(gusts) else gusts[-1]
        f = (t_report - t0) / (t1 - t0) if t1 > t0 else 0.0
        ge, gn = e0 + f * (e1 - e0), n0 + f * (n1 - n0)  # the gust at the report
        # integral of (gust - gust at report) from the report to the last sample
        ie = in_ = 0.0
        pt, pe, pn = t_report, ge, gn
        for t, e, n in islice(gusts, i, None):
            ie += 0.5 * (pe + e - 2.0 * ge) * (t - pt)
            in_ += 0.5 * (pn + n - 2.0 * gn) * (t - pt)
            pt, pe, pn = t, e, n
        de, dn = pe - ge, pn - gn
        ie += de * max(now - pt, 0.0)
        in_ += dn * max(now - pt, 0.0)
        vx = s.ground_speed * math.sin(s.course) + de
        vy = s.ground_speed * math.cos(s.course) + dn
        v = math.hypot(vx, vy)
        # dataclasses.replace(s, x=, y=, ground_speed=, course=), without its field walk
        return type(s)(s.x + ie, s.y + in_, s.z, v,
                       wrap_2pi(math.atan2(vx, vy)) if v > 1e-6 else s.course,
                       s.vertical_speed, s.t, s.turn_rate)

    def leader_estimate(self, now: float) -> LocalState | None:
        if self._last is None or not math.isfinite(now) or now - self._last.t > \
                self.params.lost_after_s:
            return None
        return self.leader_now(now)[0]

    # ------------------------------------------------------------------ guidance

    def update(self, own: LocalState, leader: LocalState | None, slot: SlotGeometry,
               now: float, *, wind: Wind | None = None) -> FormationOutput:
        p, lim = self.params, self.limits
        if not (own.is_finite() and slot_is_finite(slot) and math.isfinite(now)):
            self._mode = Mode.UNATTENDED
            return no_targets(Mode.UNATTENDED, "non-finite own state, slot or time")
        if leader is None:
            self._mode = Mode.UNATTENDED
            return no_targets(Mode.UNATTENDED, "no leader data")
        self._record_gust(now, wind)
        if leader.is_finite():
            self._ingest(leader, wind)
        if self._last is None:
            self._mode = Mode.UNATTENDED
            return no_targets(Mode.UNATTENDED, "leader report not finite")
        age = now - self._last.t
        v_leader = max(self._last.ground_speed, 0.0)
        margin = p.margin_gain * v_leader * max(age, 0.0)
        if age > p.lost_after_s:
            self._mode = Mode.UNATTENDED
            return no_targets(Mode.UNATTENDED,
                              f"leader lost: data {age:.1f} s old > {p.lost_after_s:.1f} s",
                              age=age, stale=True, margin=margin)
        stale = age > p.stale_after_s
        aggr = 1.0 / (1.0 + margin / p.margin_ref)

        lead, w = self.leader_now(now)
        errors = slot_errors(own, lead, slot)
        fwd, right = leader_frame(lead.course)
        px = lead.x + slot.along * fwd[0] + slot.cross * right[0]
        py = lead.y + slot.along * fwd[1] + slot.cross * right[1]
        v_fwd, v_right = lead.ground_speed - w * slot.cross, w * slot.along
        vsx = v_fwd * fwd[0] + v_right * right[0]
        vsy = v_fwd * fwd[1] + v_right * right[1]
        v_slot = math.hypot(vsx, vsy)
        chi = math.atan2(vsx, vsy) if v_slot > 0.1 else lead.course

        # errors along / across the slot's own track
        tf, tr = leader_frame(chi)
        dx, dy = own.x - px, own.y - py
        e_at = dx * tf[0] + dy * tf[1]
        e_ct = dx * tr[0] + dy * tr[1]

        own_turn_cap = lim.max_turn_rate(max(own.ground_speed, lim.min_speed))
        w_ff = clamp(self._rate_ahead(lead, w, now), -own_turn_cap, own_turn_cap)
        intercept = p.max_intercept_angle * aggr
        # cross-track error projected xtrack_lead_s ahead: damps the heading loop's lag
        e_ct_rate = own.ground_speed * math.sin(own.course - chi)
        corr = clamp(math.atan(p.xtrack_gain * (e_ct + p.xtrack_lead_s * e_ct_rate)),
                     -intercept, intercept)
        heading = chi - corr + w_ff * self._heading_lead(own, wind)

        v_own_along = own.ground_speed * math.cos(own.course - chi)
        dist = math.hypot(dx, dy)
        gain, ahead = p.speed_gain, p.lookahead_s
        if p.near_slot_m > 0.0 and dist < 2.0 * p.near_slot_m:
            near = min(2.0 - dist / p.near_slot_m, 1.0)  # 1 within near_slot_m, 0 at twice
            gain += near * (p.near_speed_gain - gain)
            ahead += near * (p.near_lookahead_s - ahead)
        e_pred = e_at + (v_own_along - v_slot) * ahead
        speed = v_slot - gain * e_pred

        if dist > p.join_distance and e_at < 0.0:
            blend = min((dist - p.join_distance) / p.join_distance, 1.0)
            v_fast = ground_speed_bounds(chi, wind, lim)[1]
            v_close = v_slot + (v_fast - v_slot) * aggr
            t_go = _intercept_time(-dx, -dy, vsx, vsy, max(v_fast, v_slot + 1.0))
            aim = math.atan2(px + vsx * t_go - own.x, py + vsy * t_go - own.y)
            heading += blend * wrap_pi(aim - heading)
            speed += blend * (max(v_close, speed) - speed)

        # Ground speeds this course can be flown at in the wind: the airspeed range over the
        # ground (into a headwind slower, with a tailwind faster), not the airspeed range.
        lo, hi = ground_speed_bounds(heading, wind, lim)
        if abs(w_ff) > 1e-4:  # stay within the bank limit in the turn
            speed = min(speed, max(G * math.tan(lim.max_bank) / abs(w_ff), lo))
        limited = not lo - 1e-6 <= speed <= hi + 1e-6
        speed = clamp(speed, lo, hi)
        vs = clamp(lead.vertical_speed, -lim.max_sink_rate, lim.max_climb_rate)
        altitude = lead.z + slot.up + vs * p.altitude_lead_s
        if p.join_layers and slot.join_layer and slot.join_merge > 0.0 \
                and self._mode != Mode.MAINTAIN:
            altitude = self._on_layer(altitude, slot, dist)

        if not all(math.isfinite(v) for v in (heading, speed, altitude)):
            self._mode = Mode.UNATTENDED
            return no_targets(Mode.UNATTENDED, "guidance produced a non-finite command",
                              age=age, stale=stale, margin=margin)

        err = math.sqrt(errors[0] ** 2 + errors[1] ** 2 + errors[2] ** 2)
        tol = max(p.maintain_tolerance,
                  p.maintain_fraction * math.sqrt(slot.along**2 + slot.cross**2 + slot.up**2))
        if self._mode == Mode.MAINTAIN:
            mode = Mode.MAINTAIN if err <= tol * p.maintain_hysteresis else Mode.SYNCHRONIZATION
        else:
            mode = Mode.MAINTAIN if err <= tol else Mode.SYNCHRONIZATION
        self._mode = mode
        urgency = p.urgency * aggr * (0.5 if stale else 1.0)
        why = (f"predictive: slot error {err:.1f} m, leader data {age:.1f} s old"
               + (" (stale)" if stale else "")
               + (f"; speed limited to {lo:.1f}-{hi:.1f} m/s over the ground" if limited
                  else ""))
        proposal = Proposal(Module.FORMATION, heading=wrap_2pi(heading), altitude=altitude,
                            speed=speed, urgency=urgency, mode=mode, reason=why)
        return FormationOutput(proposal, *errors, age, stale, margin, limited)

    def _heading_lead(self, own: LocalState, wind: Wind | None) -> float:
        """How far ahead of the turn the heading target is put (s): ``heading_lead_s``,
        scaled with this aircraft's airspeed over ``heading_lead_speed`` when that is set.

        A heading hold banks in proportion to its heading error, and a steady turn at rate
        ``w`` needs a bank of ``atan(V w / g)``: the error it trails the turn by, over
        ``w``, grows with the airspeed ``V``. A follower on the outside of a turn flies
        faster than its leader and one inside slower, so one fixed lead leaves the outer
        one turning too late (it flies wide, and a wide slot is faster: behind its slot
        too) and the inner one too early. The scale is kept within 0.5-2."""
        p = self.params
        if p.heading_lead_speed <= 0.0:
            return p.heading_lead_s
        v = air_heading(own, wind)[0] if wind is not None else own.ground_speed
        return p.heading_lead_s * clamp(v / p.heading_lead_speed, 0.5, 2.0)

    def _on_layer(self, altitude: float, slot: SlotGeometry, dist: float) -> float:
        """The slot's height ``altitude`` moved onto the join layer, ``dist`` m (horizontally)
        from the slot: fully beyond twice the merge distance, not at all inside it, and
        never past the altitude band (which only limits the layer: a slot outside the band
        is the leader's to fix)."""
        share = clamp((dist - slot.join_merge) / slot.join_merge, 0.0, 1.0)
        return layer_altitude(altitude, slot.join_layer * share, self._band)


def _intercept_time(rx: float, ry: float, vx: float, vy: float, speed: float) -> float:
    """Time for a pursuer at ``speed`` to meet a point at ``(rx, ry)`` moving at ``(vx, vy)``.

    Solves ``|r + v t| = speed * t`` for the smallest positive ``t``; with no solution (the
    point is faster) falls back to the distance over the speed.
    """
    a = vx * vx + vy * vy - speed * speed
    b = 2.0 * (rx * vx + ry * vy)
    c = rx * rx + ry * ry
    if abs(a) < 1e-9:
        return c / -b if b < 0.0 else math.sqrt(c) / speed
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return math.sqrt(c) / speed
    roots = [t for t in ((-b - math.sqrt(disc)) / (2 * a), (-b + math.sqrt(disc)) / (2 * a))
             if t > 0.0]
    return min(roots) if roots else math.sqrt(c) / speed
