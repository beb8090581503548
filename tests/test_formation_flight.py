"""Formation flight module: the interface, the thesis baseline and the predictive algorithm."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from supervisor.errors import ConfigError
from supervisor.formation import (
    DEFAULT_ALGORITHM,
    FormationOutput,
    PredictiveController,
    ThesisController,
    available_controllers,
    make_controller,
)
from supervisor.formation.base import slot_errors
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.predictive import PredictiveParams
from supervisor.formation.thesis import orientation
from supervisor.geodesy import LocalFrame, lla_to_ecef
from supervisor.model import AircraftLimits, GeoState, LocalState, Mode, Module, wrap_2pi
from supervisor.wind import Wind

LIM = AircraftLimits()
D = math.hypot(30.0, 30.0)
RIGHT_SLOT = SlotGeometry(-30.0, 30.0, 0.0, D - 8.0, D + 8.0, 4.0, D)
LEFT_SLOT = SlotGeometry(-30.0, -30.0, 0.0, D - 8.0, D + 8.0, -4.0, D)
ASTERN_SLOT = SlotGeometry(-40.0, 0.0, -10.0, 32.0, 48.0, 0.0, 40.0)


def at_slot(leader: LocalState, slot: SlotGeometry, t: float | None = None,
            course: float | None = None, speed: float | None = None) -> LocalState:
    """A follower exactly at ``slot`` of ``leader``."""
    s, c = math.sin(leader.course), math.cos(leader.course)
    return LocalState(leader.x + slot.along * s + slot.cross * c,
                      leader.y + slot.along * c - slot.cross * s, leader.z + slot.up,
                      leader.ground_speed if speed is None else speed,
                      leader.course if course is None else course, leader.vertical_speed,
                      leader.t if t is None else t)


def turning_leader(t: float, omega: float, v: float = 20.0) -> LocalState:
    """A leader on a circle through the origin, heading north at t = 0, turn rate ``omega``."""
    return LocalState(0.0, 0.0, 100.0, v, 0.0, 0.0, 0.0, omega).predict(t)


def broadcast(s: LocalState) -> LocalState:
    """What the radio carries: no turn rate."""
    return LocalState(s.x, s.y, s.z, s.ground_speed, s.course, s.vertical_speed, s.t)


def feed(ctrl: PredictiveController | ThesisController, own: LocalState,
         leaders: list[LocalState], slot: SlotGeometry) -> FormationOutput:
    """Give the controller a sequence of leader reports (each at its own time)."""
    out = None
    for lead in leaders:
        out = ctrl.update(own, lead, slot, lead.t)
    assert out is not None
    return out


# ------------------------------------------------------------------ interface / config


def test_make_controller_names_and_default() -> None:
    assert available_controllers() == ["predictive", "thesis"]
    assert DEFAULT_ALGORITHM == "predictive"
    assert isinstance(make_controller(), PredictiveController)
    assert isinstance(make_controller("thesis", LIM), ThesisController)
    c = make_controller("predictive", LIM, lookahead_s=2, stale_after_s=1.5)
    assert isinstance(c, PredictiveController)
    assert c.params.lookahead_s == 2.0 and c.params.stale_after_s == 1.5


@pytest.mark.parametrize(("name", "params", "needle"), [
    ("pid", {}, "unknown formation algorithm 'pid'"),
    ("thesis", {"lookahead_s": 3.0}, "unknown parameter(s) lookahead_s"),
    ("predictive", {"lookahead_s": -1.0}, "lookahead_s"),
    ("predictive", {"lookahead_s": "3"}, "must be a number"),
    ("predictive", {"lookahead_s": True}, "must be a number"),
    ("predictive", {"xtrack_gain": math.nan}, "finite"),
    ("predictive", {"stale_after_s": 5.0, "lost_after_s": 4.0}, "lost_after_s"),
    ("predictive", {"max_intercept_angle": 2.0}, "max_intercept_angle"),
    ("thesis", {"line_offset": -0.1}, "line_offset"),
])
def test_make_controller_rejects_bad_config(name: str, params: dict[str, object],
                                            needle: str) -> None:
    with pytest.raises(ConfigError) as e:
        make_controller(name, LIM, **params)
    assert needle in str(e.value)
    assert str(e.value).startswith("formation.")


def test_impossible_limits_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="min_speed"):
        make_controller("predictive", AircraftLimits(min_speed=30.0))
    with pytest.raises(ConfigError, match="max_bank"):
        make_controller("thesis", AircraftLimits(max_bank=0.0))


@pytest.mark.parametrize("name", ["thesis", "predictive"])
def test_no_leader_is_unattended_without_targets(name: str) -> None:
    ctrl = make_controller(name, LIM)
    own = LocalState(0, 0, 100, 20, 0, 0, 0)
    out = ctrl.update(own, None, RIGHT_SLOT, 0.0)
    assert out.proposal.source == Module.FORMATION
    assert out.proposal.mode == Mode.UNATTENDED and not out.has_targets
    assert math.isnan(out.slot_error_along) and math.isnan(out.leader_age)


@pytest.mark.parametrize("name", ["thesis", "predictive"])
def test_non_finite_input_never_crashes(name: str) -> None:
    ctrl = make_controller(name, LIM)
    own = LocalState(0, 0, 100, 20, 0, 0, 0)
    bad = LocalState(math.nan, 0, 100, 20, 0, 0, 0)
    for o, lead in ((own, bad), (bad, own), (own, LocalState(0, 0, 100, math.inf, 0, 0, 0))):
        out = ctrl.update(o, lead, RIGHT_SLOT, 0.0)
        assert out.proposal.mode == Mode.UNATTENDED and not out.has_targets


# ------------------------------------------------------------------ thesis


def thesis_out(own: LocalState, slot: SlotGeometry, course: float = 0.0) -> FormationOutput:
    """Thesis output for a leader at the origin flying ``course``, reports 0.2 s apart."""
    ctrl = ThesisController(LIM)
    a = LocalState(0, 0, 100, 20, course, 0, -0.2)
    b = a.predict(0.0)
    assert ctrl.update(own, a, slot, -0.2).proposal.mode == Mode.UNATTENDED  # needs two
    return ctrl.update(own, b, slot, 0.0)


def test_thesis_equation_7_1_sides() -> None:
    a, b = LocalState(0, 0, 0, 20, 0, 0, 0), LocalState(0, 10, 0, 20, 0, 0, 1)
    assert orientation(a, b, LocalState(-5, 5, 0, 0, 0, 0, 0)) > 0  # west of a north track
    assert orientation(a, b, LocalState(5, 5, 0, 0, 0, 0, 0)) < 0


@pytest.mark.parametrize(("pos", "slot", "offset_deg", "mode"), [
    ((30.0, -30.0), RIGHT_SLOT, 0.0, Mode.MAINTAIN),        # in place
    ((-30.0, -30.0), RIGHT_SLOT, 4.0, Mode.SYNCHRONIZATION),   # left, wants right: greater
    ((30.0, -30.0), LEFT_SLOT, -4.0, Mode.SYNCHRONIZATION),    # right, wants left: smaller
    ((60.0, -60.0), RIGHT_SLOT, -4.0, Mode.SYNCHRONIZATION),   # right side, too far: toward
    ((-60.0, -60.0), LEFT_SLOT, 4.0, Mode.SYNCHRONIZATION),    # left side, too far: toward
    ((10.0, -10.0), RIGHT_SLOT, 0.0, Mode.SYNCHRONIZATION),    # too close: same heading
])
def test_thesis_approach_offsets(pos: tuple[float, float], slot: SlotGeometry,
                                 offset_deg: float, mode: Mode) -> None:
    own = LocalState(pos[0], pos[1], 100, 20, 0, 0, 0)
    out = thesis_out(own, slot)
    p = out.proposal
    assert p.heading == pytest.approx(wrap_2pi(math.radians(offset_deg)))
    assert p.mode == mode
    assert p.speed == pytest.approx(20.0) and p.altitude == pytest.approx(100.0)


def test_thesis_uses_reported_heading_altitude_speed_and_wraps() -> None:
    lead = LocalState(0, 0, 100, 22, math.radians(358.0), 0.5, 0)
    slot = SlotGeometry(-30, 30, -12.0, 30, 50, 4.0, 42)
    ctrl = ThesisController(LIM)
    # follower left of the track while the slot is on the right: +4 deg, wrapping past north
    own = at_slot(lead, SlotGeometry(-30, -30, 0, 0, 0))
    ctrl.update(own, lead.predict(-0.2), slot, -0.2)
    out = ctrl.update(own, lead, slot, 0.0)
    assert out.proposal.heading == pytest.approx(math.radians(2.0))
    assert out.proposal.altitude == pytest.approx(88.0)
    assert out.proposal.speed == pytest.approx(22.0)


def test_thesis_line_astern_steers_back_to_the_track() -> None:
    right = thesis_out(LocalState(8, -40, 90, 20, 0, 0, 0), ASTERN_SLOT)
    left = thesis_out(LocalState(-8, -40, 90, 20, 0, 0, 0), ASTERN_SLOT)
    on = thesis_out(LocalState(1, -40, 90, 20, 0, 0, 0), ASTERN_SLOT)
    assert right.proposal.heading == pytest.approx(math.radians(356.0))
    assert left.proposal.heading == pytest.approx(math.radians(4.0))
    assert on.proposal.heading == pytest.approx(0.0) and on.proposal.mode == Mode.MAINTAIN
    assert on.proposal.altitude == pytest.approx(90.0)


def test_thesis_keeps_older_reports_out() -> None:
    ctrl = ThesisController(LIM)
    own = LocalState(-30, -30, 100, 20, 0, 0, 0)
    ctrl.update(own, LocalState(0, 0, 100, 20, 0, 0, 1.0), RIGHT_SLOT, 1.0)
    out = ctrl.update(own, LocalState(0, -50, 100, 20, 0, 0, 0.5), RIGHT_SLOT, 1.1)
    assert out.proposal.mode == Mode.UNATTENDED  # an older report is not a second position
    out = ctrl.update(own, LocalState(0, 4, 100, 20, 0, 0, 1.2), RIGHT_SLOT, 1.2)
    assert out.proposal.heading == pytest.approx(math.radians(4.0))


def test_thesis_leader_turning_through_the_followers_side() -> None:
    """§4.4: the leader turns toward its right-side follower and ends up on its right."""
    ctrl = ThesisController(LIM)
    own = LocalState(35.0, 30.0, 100, 20, 0, 0, 0)  # right of a northbound leader
    ctrl.update(own, LocalState(0, 0, 100, 20, 0, 0, 0.0), RIGHT_SLOT, 0.0)
    assert ctrl.update(own, LocalState(0, 4, 100, 20, 0, 0, 0.2), RIGHT_SLOT,
                       0.2).proposal.mode == Mode.MAINTAIN
    # the leader turned right on a tight circle and flies east, now south of the follower:
    # the follower is on its left
    turned = [LocalState(20, 24, 100, 20, math.radians(90), 0, 5.0),
              LocalState(24, 24, 100, 20, math.radians(90), 0, 5.2)]
    out = feed(ctrl, own, turned, RIGHT_SLOT)
    assert out.proposal.mode == Mode.SYNCHRONIZATION
    assert out.proposal.heading == pytest.approx(math.radians(94.0))  # leader + 4 deg


def geo_pair(frame: LocalFrame, lat: float, lon: float, course_deg: float,
             side_m: float) -> tuple[LocalState, LocalState, LocalState]:
    """Two leader reports 100 m apart on ``course_deg`` and a follower ``side_m`` to the right,
    built in geodetic terms and brought into ``frame``."""
    c = math.radians(course_deg)
    e0, n0, _ = frame.to_enu(lat, lon, 100.0)
    pts = [(e0, n0), (e0 + 100 * math.sin(c), n0 + 100 * math.cos(c)),
           (e0 + 80 * math.sin(c) + side_m * math.cos(c),
            n0 + 80 * math.cos(c) - side_m * math.sin(c))]
    states = []
    for i, (e, n) in enumerate(pts):
        la, lo, h = frame.to_lla(e, n, 100.0)
        states.append(frame.to_local(GeoState(float(la), float(lo), float(h), 20.0, c, 0.0,
                                              float(i))))
    return states[0], states[1], states[2]


@pytest.mark.parametrize(("lat", "lon", "course"), [
    (78.2, 15.6, 45.0),      # Svalbard
    (-77.8, 166.7, 120.0),   # McMurdo: ECEF x/y mirrors sides in the south
    (10.0, 179.9995, 90.0),  # eastbound across the dateline
    (-45.0, -179.9995, 270.0),
])
def test_thesis_side_in_local_frame_at_high_latitude_and_across_dateline(
        lat: float, lon: float, course: float) -> None:
    frame = LocalFrame(lat, lon, 0.0)
    for side_m, want in ((40.0, "right"), (-40.0, "left")):
        a, b, c = geo_pair(frame, lat, lon, course, side_m)
        det = orientation(a, b, c)
        assert (det < 0) == (want == "right")
        ctrl = ThesisController(LIM)
        ctrl.update(c, a, RIGHT_SLOT, 0.0)
        out = ctrl.update(c, b, RIGHT_SLOT, 1.0)
        # on the right at ~45 m: maintain; on the left: turn right (+4 deg)
        expect = 0.0 if want == "right" else 4.0
        assert out.proposal.heading == pytest.approx(wrap_2pi(math.radians(course + expect)),
                                                     abs=1e-3)
    if lat < 0:  # the thesis's ECEF x/y version decides the opposite side down here
        a_lla = frame.to_lla(a.x, a.y, a.z)
        b_lla = frame.to_lla(b.x, b.y, b.z)
        c_lla = frame.to_lla(c.x, c.y, c.z)
        ax, ay, _ = lla_to_ecef(*a_lla)
        bx, by, _ = lla_to_ecef(*b_lla)
        cx, cy, _ = lla_to_ecef(*c_lla)
        ecef_det = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
        assert (ecef_det > 0) != (orientation(a, b, c) > 0)


# ------------------------------------------------------------------ predictive


def test_predictive_in_slot_straight_is_maintain_and_matches_leader() -> None:
    ctrl = PredictiveController(LIM)
    leaders = [LocalState(0, 20 * t, 100, 20, 0, 0, t) for t in (0.0, 0.2, 0.4)]
    own = at_slot(leaders[-1], RIGHT_SLOT)
    out = feed(ctrl, own, leaders, RIGHT_SLOT)
    p = out.proposal
    assert p.mode == Mode.MAINTAIN and not out.leader_stale
    assert p.heading == pytest.approx(0.0, abs=1e-9) or p.heading == pytest.approx(2 * math.pi)
    assert p.speed == pytest.approx(20.0)
    assert p.altitude == pytest.approx(100.0)
    assert out.slot_error == pytest.approx(0.0, abs=1e-9)


def test_predictive_estimates_turn_rate_from_courses() -> None:
    ctrl = PredictiveController(LIM)
    omega = 0.15
    own = LocalState(0, -50, 100, 20, 0, 0, 0)
    feed(ctrl, own, [broadcast(turning_leader(0.2 * k, omega)) for k in range(30)], RIGHT_SLOT)
    assert ctrl.turn_rate_estimate == pytest.approx(omega, rel=1e-3)


@pytest.mark.parametrize(("slot", "inside"), [(RIGHT_SLOT, True), (LEFT_SLOT, False)])
def test_predictive_leader_turning_through_the_followers_side(slot: SlotGeometry,
                                                              inside: bool) -> None:
    """The leader turns right: toward (and past) the right-side follower. The inside
    follower slows by about (R - cross)/R, the outside one speeds up, and both lead the turn."""
    omega, v = 0.12, 20.0
    ctrl = PredictiveController(LIM)
    reports = [broadcast(turning_leader(0.2 * k, omega, v)) for k in range(25)]
    now = reports[-1].t
    truth = turning_leader(now, omega, v)
    v_fwd, v_lat = v - omega * slot.cross, omega * slot.along
    expect = math.hypot(v_fwd, v_lat)
    slot_course = truth.course + math.atan2(v_lat, v_fwd)
    own = at_slot(truth, slot, course=wrap_2pi(slot_course), speed=expect)
    out = feed(ctrl, own, reports, slot)
    p = out.proposal
    assert p.speed is not None and p.heading is not None
    assert p.speed == pytest.approx(max(expect, LIM.min_speed), abs=0.3)
    assert (p.speed < v) == inside
    lead_angle = math.remainder(p.heading - slot_course, 2 * math.pi)
    assert lead_angle == pytest.approx(omega * ctrl.params.heading_lead_s, abs=0.02)
    assert out.slot_error < 0.5 and p.mode == Mode.MAINTAIN


def test_predictive_heading_lead_grows_with_the_follower_s_airspeed() -> None:
    """A bank-from-heading-error autopilot trails a turn by an error that grows with its
    airspeed: with ``heading_lead_speed`` set, the outside follower (faster than its leader)
    leads the turn by more than ``heading_lead_s``, the inside one by less, each in
    proportion to its speed; without it both lead by ``heading_lead_s``. In wind the scale
    is the airspeed, not the ground speed."""
    omega, v, lead_s = 0.12, 20.0, 2.0
    reports = [broadcast(turning_leader(0.2 * k, omega, v)) for k in range(25)]
    now = reports[-1].t
    truth = turning_leader(now, omega, v)

    def lead(slot: SlotGeometry, params: PredictiveParams) -> tuple[float, float]:
        v_fwd, v_lat = v - omega * slot.cross, omega * slot.along
        speed = math.hypot(v_fwd, v_lat)
        slot_course = wrap_2pi(truth.course + math.atan2(v_lat, v_fwd))
        own = at_slot(truth, slot, course=slot_course, speed=speed)
        ctrl = PredictiveController(LIM, params)
        out = feed(ctrl, own, reports, slot)
        assert out.proposal.heading is not None
        return math.remainder(out.proposal.heading - slot_course, 2 * math.pi), speed

    fixed = PredictiveParams(heading_lead_s=lead_s)
    scaled = PredictiveParams(heading_lead_s=lead_s, heading_lead_speed=v)
    for slot in (RIGHT_SLOT, LEFT_SLOT):
        angle, _ = lead(slot, fixed)
        assert angle == pytest.approx(omega * lead_s, abs=0.02)
    inner, v_in = lead(RIGHT_SLOT, scaled)
    outer, v_out = lead(LEFT_SLOT, scaled)
    assert v_in < v < v_out
    assert inner == pytest.approx(omega * lead_s * v_in / v, abs=0.02)
    assert outer == pytest.approx(omega * lead_s * v_out / v, abs=0.02)
    assert inner < omega * lead_s < outer
    # in wind the scale is the airspeed: 25 m/s over the ground in a 5 m/s tailwind is 20
    ctrl = PredictiveController(LIM, scaled)
    own = LocalState(0.0, 0.0, 100.0, 25.0, 0.0, 0.0, 0.0)
    assert ctrl._heading_lead(own, Wind(east=0.0, north=5.0)) == pytest.approx(lead_s)
    assert ctrl._heading_lead(own, None) == pytest.approx(lead_s * 25.0 / v)
    with pytest.raises(ConfigError, match="heading_lead_speed"):
        PredictiveParams(heading_lead_speed=-1.0)


def test_predictive_dead_reckons_three_second_old_data_in_a_constant_turn() -> None:
    omega, delay = 0.15, 3.0
    pred, thesis = PredictiveController(LIM), ThesisController(LIM)
    reports = [broadcast(turning_leader(0.2 * k, omega)) for k in range(40)]
    now = reports[-1].t + delay
    own = at_slot(turning_leader(now, omega), LEFT_SLOT)
    for r in reports:
        out_p = pred.update(own, r, LEFT_SLOT, r.t + delay)
        out_t = thesis.update(own, r, LEFT_SLOT, r.t + delay)
    assert out_p.leader_age == pytest.approx(delay)
    assert out_p.leader_stale  # 3 s > stale_after_s (2 s)
    # dead-reckoned: the follower, exactly in the true slot, is told it is in the slot
    assert out_p.slot_error < 1.0
    truth_err = slot_errors(own, turning_leader(now, omega), LEFT_SLOT)
    assert math.hypot(*truth_err) < 1e-6
    # while the thesis, believing the 3 s old report, sees tens of metres
    assert out_t.slot_error > 40.0
    assert out_p.margin == pytest.approx(0.1 * 20.0 * delay)


def test_predictive_data_age_grows_margin_then_stale_then_lost() -> None:
    ctrl = PredictiveController(LIM)
    lead = LocalState(0, 0, 100, 20, 0, 0, 0.0)
    own = at_slot(lead, RIGHT_SLOT)
    ctrl.update(own, lead, RIGHT_SLOT, 0.0)
    ages = [0.0, 1.0, 1.9, 2.5, 5.0, 9.9, 10.5, 30.0]
    outs = {a: ctrl.update(own.predict(a), lead, RIGHT_SLOT, a) for a in ages}
    margins = [outs[a].margin for a in ages]
    assert margins == sorted(margins) and margins[0] == 0.0 and margins[-1] > 0
    for a in (0.0, 1.0, 1.9):
        assert not outs[a].leader_stale and outs[a].has_targets
    for a in (2.5, 5.0, 9.9):
        assert outs[a].leader_stale and outs[a].has_targets
        assert outs[a].proposal.urgency < outs[0.0].proposal.urgency / 2
    for a in (10.5, 30.0):
        assert outs[a].leader_stale and not outs[a].has_targets
        assert outs[a].proposal.mode == Mode.UNATTENDED and "lost" in outs[a].proposal.reason
    # a fresh report brings it back
    back = ctrl.update(own.predict(31.0), lead.predict(31.0), RIGHT_SLOT, 31.0)
    assert back.has_targets and not back.leader_stale


def test_predictive_lost_after_is_configurable() -> None:
    ctrl = make_controller("predictive", LIM, stale_after_s=0.5, lost_after_s=1.0)
    lead = LocalState(0, 0, 100, 20, 0, 0, 0.0)
    own = at_slot(lead, RIGHT_SLOT)
    assert ctrl.update(own, lead, RIGHT_SLOT, 0.9).has_targets
    assert not ctrl.update(own, lead, RIGHT_SLOT, 1.1).has_targets


def test_predictive_joins_from_afar_faster_than_the_leader() -> None:
    ctrl = PredictiveController(LIM)
    lead = LocalState(0, 0, 100, 20, 0, 0, 0.0)
    own = LocalState(-200, -600, 80, 20, math.radians(30), 0, 0.0)
    out = ctrl.update(own, lead, RIGHT_SLOT, 0.0)
    p = out.proposal
    assert p.mode == Mode.SYNCHRONIZATION and p.speed == pytest.approx(LIM.max_speed)
    assert p.heading is not None and 0.0 < p.heading < math.radians(45)  # toward the slot
    # far ahead of the slot: slowest speed, let the leader catch up
    ahead = ctrl.update(LocalState(30, 400, 100, 20, 0, 0, 0.0), lead, RIGHT_SLOT, 0.0)
    assert ahead.proposal.speed == pytest.approx(LIM.min_speed)


def _speed_behind(params: PredictiveParams, behind: float, own_speed: float = 20.0) -> float:
    """The commanded speed of a follower ``behind`` metres behind its slot of a leader flying
    straight north at 20 m/s, flying ``own_speed`` on the slot's course."""
    ctrl = PredictiveController(LIM, params)
    lead = LocalState(0, 0, 100, 20, 0, 0, 0.0)
    slot = at_slot(lead, RIGHT_SLOT)
    own = LocalState(slot.x, slot.y - behind, slot.z, own_speed, 0.0, 0.0, 0.0)
    p = ctrl.update(own, lead, RIGHT_SLOT, 0.0).proposal
    assert p.speed is not None
    return p.speed


def test_predictive_speed_loop_is_stiffer_near_the_slot() -> None:
    """Within ``near_slot_m`` the along error is closed with ``near_speed_gain`` over
    ``near_lookahead_s``; beyond twice that with ``speed_gain`` over ``lookahead_s`` (a
    follower joining, rejoining or coming back from an escape closes as gently as it
    always did); in between the two are blended, so the command is continuous."""
    p = PredictiveParams()
    assert _speed_behind(p, 1.0) == pytest.approx(20.0 + p.near_speed_gain * 1.0)
    # closing at 0.5 m/s: the error is projected near_lookahead_s ahead, not lookahead_s
    assert _speed_behind(p, 1.0, 20.5) == pytest.approx(
        20.0 - p.near_speed_gain * (-1.0 + 0.5 * p.near_lookahead_s))
    far = 2.0 * p.near_slot_m + 1.0
    assert _speed_behind(p, far) == pytest.approx(20.0 + p.speed_gain * far)
    half = 1.5 * p.near_slot_m  # halfway through the blend
    gain = 0.5 * (p.speed_gain + p.near_speed_gain)
    assert _speed_behind(p, half) == pytest.approx(20.0 + gain * half)
    edge = [_speed_behind(p, d) for d in (2.0 * p.near_slot_m - 1e-6, 2.0 * p.near_slot_m)]
    assert edge[0] == pytest.approx(edge[1], abs=1e-5)
    plain = PredictiveParams(near_slot_m=0.0)  # off: one law everywhere
    assert _speed_behind(plain, 1.0) == pytest.approx(20.0 + plain.speed_gain * 1.0)
    for bad in ("near_slot_m", "near_speed_gain", "near_lookahead_s"):
        with pytest.raises(ConfigError, match=bad):
            PredictiveParams(**{bad: -1.0})


def test_predictive_closes_the_last_decimetres_in_seconds() -> None:
    """A follower left 0.5 m behind its slot after a turn, on an autopilot whose speed
    follows its command a second late: within 10 cm in under 8 s with the near-slot loop,
    while the gentle loop alone still has more than that after 8 s."""
    def settle(params: PredictiveParams) -> float:
        ctrl = PredictiveController(LIM, params)
        e, v, dt = -0.5, 20.0, 0.1
        for k in range(400):
            t = k * dt
            lead = LocalState(0, 20.0 * t, 100, 20, 0, 0, t)
            slot = at_slot(lead, RIGHT_SLOT)
            own = LocalState(slot.x, slot.y + e, slot.z, v, 0.0, 0.0, t)
            cmd = ctrl.update(own, lead, RIGHT_SLOT, t).proposal.speed
            assert cmd is not None
            v += (cmd - v) * dt / 1.0  # the autopilot's speed hold, first order
            e += (v - 20.0) * dt
            if abs(e) < 0.1 and abs(v - 20.0) < 0.05:
                return t
        return math.inf
    assert settle(PredictiveParams()) < 8.0
    assert settle(PredictiveParams(near_slot_m=0.0)) > 8.0


def test_predictive_cross_track_correction_is_capped() -> None:
    ctrl = PredictiveController(LIM)
    lead = LocalState(0, 0, 100, 20, 0, 0, 0.0)
    far_right = LocalState(130, -30, 100, 20, 0, 0, 0.0)  # 100 m right of the slot
    far_left = LocalState(-70, -30, 100, 20, 0, 0, 0.0)
    r = ctrl.update(far_right, lead, RIGHT_SLOT, 0.0).proposal.heading
    ctrl.reset()
    lft = ctrl.update(far_left, lead, RIGHT_SLOT, 0.0).proposal.heading
    assert r == pytest.approx(math.radians(315.0), abs=1e-6)
    assert lft == pytest.approx(math.radians(45.0), abs=1e-6)


def test_predictive_mode_hysteresis() -> None:
    ctrl = PredictiveController(LIM)
    lead = LocalState(0, 0, 100, 20, 0, 0, 0.0)
    tol = max(5.0, 0.15 * D)

    def mode_at(err: float) -> Mode | None:
        own = at_slot(lead, RIGHT_SLOT)
        own = LocalState(own.x, own.y - err, own.z, 20, 0, 0, 0)
        return ctrl.update(own, lead, RIGHT_SLOT, 0.0).proposal.mode

    assert mode_at(1.2 * tol) == Mode.SYNCHRONIZATION
    assert mode_at(0.9 * tol) == Mode.MAINTAIN
    assert mode_at(1.2 * tol) == Mode.MAINTAIN  # within the hysteresis band
    assert mode_at(1.6 * tol) == Mode.SYNCHRONIZATION
    assert mode_at(1.2 * tol) == Mode.SYNCHRONIZATION


def test_predictive_climbing_leader_altitude_fed_forward_and_limited() -> None:
    ctrl = PredictiveController(LIM)
    climb = 3 * 0.3048
    lead = LocalState(0, 0, 100, 20, 0, climb, 0.0)
    own = at_slot(lead.predict(3.0), ASTERN_SLOT)
    out = ctrl.update(own, lead, ASTERN_SLOT, 3.0)
    assert out.proposal.altitude == pytest.approx(100 + 3 * climb - 10 + 2.0 * climb)
    rocket = LocalState(0, 0, 100, 20, 0, 50.0, 0.0)
    ctrl.reset()
    out = ctrl.update(own, rocket, ASTERN_SLOT, 1.0)
    assert out.proposal.altitude == pytest.approx(100 + LIM.max_climb_rate * 3.0 - 10)


def test_predictive_ignores_out_of_order_reports_and_resets() -> None:
    ctrl = PredictiveController(LIM)
    own = LocalState(30, -30, 100, 20, 0, 0, 0.0)
    ctrl.update(own, LocalState(0, 0, 100, 20, 0, 0, 1.0), RIGHT_SLOT, 1.0)
    out = ctrl.update(own, LocalState(500, 500, 100, 20, 2.0, 0, 0.5), RIGHT_SLOT, 1.0)
    assert out.slot_error == pytest.approx(0.0, abs=1e-9) and ctrl.turn_rate_estimate == 0.0
    ctrl.reset()
    assert ctrl.update(own, None, RIGHT_SLOT, 1.0).proposal.mode == Mode.UNATTENDED


# ------------------------------------------------------------------ properties

finite = st.floats(allow_nan=False, allow_infinity=False)
states = st.builds(
    LocalState,
    x=st.floats(-5e4, 5e4), y=st.floats(-5e4, 5e4), z=st.floats(-500, 5000),
    ground_speed=st.floats(0.0, 80.0), course=st.floats(-10.0, 10.0),
    vertical_speed=st.floats(-20.0, 20.0), t=st.floats(-20.0, 20.0),
    turn_rate=st.one_of(st.just(0.0), st.floats(-2.0, 2.0)),
)
slots = st.builds(
    SlotGeometry, along=st.floats(-300, 300), cross=st.floats(-300, 300),
    up=st.floats(-100, 100), distance_min=st.floats(0, 100), distance_max=st.floats(0, 500),
    steering_factor=st.floats(-10, 10), desired_distance=st.floats(0, 300))


@settings(max_examples=300, deadline=None)
@given(name=st.sampled_from(["thesis", "predictive"]), own=states,
       leaders=st.lists(states, min_size=1, max_size=4), slot=slots,
       now=st.floats(-20.0, 40.0))
def test_commands_always_within_limits(name: str, own: LocalState, leaders: list[LocalState],
                                       slot: SlotGeometry, now: float) -> None:
    ctrl = make_controller(name, LIM)
    for lead in leaders:
        out = ctrl.update(own, lead, slot, now)
        p = out.proposal
        assert p.source == Module.FORMATION
        assert p.mode in (Mode.UNATTENDED, Mode.SYNCHRONIZATION, Mode.MAINTAIN)
        assert 0.0 <= p.urgency <= 1.0
        if p.speed is not None:
            assert LIM.min_speed <= p.speed <= LIM.max_speed
        if p.heading is not None:
            assert 0.0 <= p.heading < 2 * math.pi
        if p.altitude is not None:
            assert math.isfinite(p.altitude)
        assert out.margin >= 0.0 and math.isfinite(out.margin)
        if out.has_targets:
            assert p.heading is not None and p.speed is not None and p.altitude is not None
            assert math.isfinite(out.slot_error)


@settings(max_examples=100, deadline=None)
@given(omega=st.floats(-0.25, 0.25), delay=st.floats(0.0, 3.0),
       slot=st.sampled_from([RIGHT_SLOT, LEFT_SLOT, ASTERN_SLOT]))
def test_dead_reckoning_lands_near_truth_for_a_constant_turn(omega: float, delay: float,
                                                             slot: SlotGeometry) -> None:
    ctrl = PredictiveController(LIM)
    reports = [broadcast(turning_leader(0.2 * k, omega)) for k in range(30)]
    now = reports[-1].t + delay
    own = at_slot(turning_leader(now, omega), slot)
    for r in reports:
        out = ctrl.update(own, r, slot, r.t + delay)
    assert out.slot_error < 0.5
    assert out.leader_stale == (delay > ctrl.params.stale_after_s)
