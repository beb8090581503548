"""A peer whose supervisor died: its autopilot's offboard-loss action, predicted and avoided.

The formation file says per drone what its autopilot does when its supervisor falls silent
(``offboard_loss``); the avoidance module then tracks a peer silent past its command
timeout along that path (``supervisor.avoidance.fallback``) instead of a straight line.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
from typing import Any

import numpy as np
import pytest

from supervisor.avoidance import AvoidanceOutput, AvoidanceParams, CollisionAvoidance, resolution
from supervisor.avoidance.fallback import (
    CONTINUE_ERROR_MAX_M,
    ENTRY_LAGS_S,
    MODEL_ERROR_MAX_M,
    UNKNOWN_PLAN_MARGIN_MAX_M,
    OffboardTrack,
    fallen_silent,
    offboard_tracks,
    reach_deviation,
)
from supervisor.formation.spec import FormationSpecError, parse_formation
from supervisor.model import AircraftLimits, LocalState, OffboardLoss, Proposal, wrap_pi
from supervisor.model import Module as Mod

LIMITS = AircraftLimits()
LOITER = OffboardLoss("loiter", 1.0, 150.0, 1)
PARAMS = AvoidanceParams(personal_space=20.0, emergency_space=10.0,
                         margin_per_second_of_age=1.5)


def report(x: float = 0.0, y: float = 0.0, course: float = 0.0, t: float = 0.0,
           v: float = 20.0) -> LocalState:
    return LocalState(x, y, 100.0, v, course, 0.0, t)


def flown(track: OffboardTrack, t_end: float, wind: tuple[float, float] = (0.0, 0.0)
          ) -> np.ndarray:
    track.advance(t_end, *wind)
    return track.positions(np.arange(track.last.t, t_end, 0.5))


# ---------------------------------------------------------------------- who fell silent


def test_fallen_silent_is_silence_beyond_the_freshest_other_peer() -> None:
    losses = {2: OffboardLoss("loiter", 1.0), 3: OffboardLoss("continue", 3.0)}
    # the link's 0.8 s latency is in every age; peer 2 is 4 s older than peer 3
    assert fallen_silent({2: 4.8, 3: 0.8}, losses) == {2: pytest.approx(3.0)}
    # within its timeout plus the grace: not yet
    assert fallen_silent({2: 2.7, 3: 0.8}, losses) == {}
    # peer 3's autopilot waits 3 s before it flies on its own; an unknown one 1 s
    assert fallen_silent({2: 0.8, 3: 4.8}, losses) == {}
    assert fallen_silent({2: 0.8, 3: 5.9}, losses) == {3: pytest.approx(2.1)}
    assert fallen_silent({2: 0.8, 9: 4.8}, losses) == {9: pytest.approx(3.0)}
    # all silent together (a blackout, the own radio), or nobody to compare with: none
    assert fallen_silent({2: 9.0, 3: 9.1}, losses) == {}
    assert fallen_silent({2: 30.0}, losses) == {}
    # two equally fresh peers are each other's freshest other
    assert fallen_silent({2: 0.5, 3: 0.5, 4: 9.0}, {}) == {4: pytest.approx(7.5)}


def test_reach_deviation_is_the_tightest_turn_off_the_straight_line() -> None:
    w = LIMITS.max_turn_rate(20.0)
    r = 20.0 / w
    assert reach_deviation(20.0, w, 0.0) == 0.0
    assert reach_deviation(20.0, w, -1.0) == 0.0
    assert reach_deviation(0.0, w, 5.0) == 0.0
    # small turns: about v w t^2 / 2 abeam
    assert reach_deviation(20.0, w, 0.5) == pytest.approx(20.0 * w * 0.25 / 2, rel=0.05)
    # the end of the tightest turn, 3 s into it: R (sin wt, 1 - cos wt) from v t straight on
    t, th = 3.0, 3.0 * w
    expected = math.hypot(20.0 * t - r * math.sin(th), r * (1.0 - math.cos(th)))
    assert expected < UNKNOWN_PLAN_MARGIN_MAX_M
    assert reach_deviation(20.0, w, t) == pytest.approx(expected)
    # it only grows, up to its cap
    d = [reach_deviation(20.0, w, k * 0.5) for k in range(60)]
    assert all(b >= a for a, b in itertools.pairwise(d))
    assert d[-1] == UNKNOWN_PLAN_MARGIN_MAX_M


# ---------------------------------------------------------------------- the prediction


def test_straight_on_until_the_timeout_and_for_continue() -> None:
    last = report(course=math.pi / 2, t=10.0)  # flying east
    (cont,) = offboard_tracks(last, OffboardLoss("continue", 1.0), LIMITS)
    p = flown(cont, 40.0)
    assert p[:, 0] == pytest.approx(20.0 * (np.arange(10.0, 40.0, 0.5) - 10.0))
    assert p[:, 1] == pytest.approx(0.0) and p[:, 2] == pytest.approx(100.0)
    for track in offboard_tracks(last, LOITER, LIMITS):
        before = track.positions(np.array([10.5, track.t0]))
        assert before[:, 0] == pytest.approx([10.0, 20.0 * (track.t0 - 10.0)])
        assert before[:, 1] == pytest.approx(0.0)
        assert track.state(10.5).turn_rate == 0.0
        assert track.model_margin(11.0) == 0.0


def test_own_plan_is_not_modelled() -> None:
    assert offboard_tracks(report(), OffboardLoss("own_plan"), LIMITS) == ()


@pytest.mark.parametrize("direction", [1, -1])
@pytest.mark.parametrize("wind", [(0.0, 0.0), (8.0, 0.0), (0.0, -8.0)])
def test_a_loiter_spirals_out_onto_the_circle_about_where_it_let_go(
        direction: int, wind: tuple[float, float]) -> None:
    loss = OffboardLoss("loiter", 1.0, 150.0, direction)
    tracks = offboard_tracks(report(), loss, LIMITS)
    assert len(tracks) == len(ENTRY_LAGS_S)
    for track in tracks:
        centre = track.positions(np.array([track.t0]))[0]
        p = flown(track, 200.0, wind)[-120:]  # the last minute
        r = np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1])
        assert r.min() > 0.8 * 150.0 and r.max() < 1.2 * 150.0, (r.min(), r.max())
        # clockwise (+1) seen from above: the position vector turns clockwise
        a = np.unwrap(np.arctan2(p[:, 0] - centre[0], p[:, 1] - centre[1]))
        assert np.sign(a[-1] - a[0]) == direction
        # it turns into the loiter's side at once, in still air at no more than the bank
        # limit (in wind the course turns faster downwind than the heading does)
        s = track.state(track.t0 + 3.0)
        assert np.sign(s.turn_rate) == direction
        if wind == (0.0, 0.0):
            assert abs(s.turn_rate) <= LIMITS.max_turn_rate(LIMITS.cruise_speed) + 1e-9


def test_the_model_margin_grows_from_the_timeout_and_is_capped() -> None:
    (track, *_) = offboard_tracks(report(t=5.0), LOITER, LIMITS)
    assert track.model_margin(6.0) == 0.0
    assert 0.0 < track.model_margin(8.0) < track.model_margin(10.0)
    assert track.model_margin(600.0) == MODEL_ERROR_MAX_M
    # holding the last targets: the commanded heading was never heard, so it grows too
    (cont,) = offboard_tracks(report(t=5.0), OffboardLoss("continue", 1.0), LIMITS)
    assert cont.model_margin(6.0) == 0.0 < cont.model_margin(8.0)
    assert cont.model_margin(600.0) == CONTINUE_ERROR_MAX_M


# ---------------------------------------------------------------------- the avoidance


def _ca(known: bool = True) -> CollisionAvoidance:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    if known:
        ca.offboard_losses = {2: LOITER, 3: LOITER}
    return ca


def test_a_silent_loitering_peer_is_tracked_only_while_another_is_heard() -> None:
    """8 s after its last report peer 2 is well into its loiter's turn, not 160 m straight
    on; when peer 3 is silent too it is the own radio that failed, and peer 2 keeps the
    straight track."""
    own = report(100.0, 0.0, t=8.0)
    dead = report(0.0, 0.0, t=0.0)
    live = report(-60.0, 100.0, t=7.9)
    ca = _ca()
    th = {t.peer_id: t for t in ca.assess(own, {2: dead, 3: live}, 8.0)}
    straight = math.hypot(100.0, 160.0)
    assert th[2].distance < straight - 30.0
    assert ca.counters["offboard_loss_tracked"] == 1
    ca.assess(own, {2: dead, 3: live}, 8.1)
    assert ca.counters["offboard_loss_tracked"] == 1  # the same silence counts once
    # within the timeout plus grace: the link may merely have dropped a few frames
    early = {t.peer_id: t for t in _ca().assess(report(100.0, 0.0, t=1.5),
                                                {2: dead, 3: live}, 1.5)}
    assert early[2].distance == pytest.approx(math.hypot(100.0, 30.0))
    both_old = {2: dead, 3: report(-60.0, 100.0, t=0.0)}
    ca = _ca()
    th = {t.peer_id: t for t in ca.assess(own, both_old, 8.0)}
    assert th[2].distance == pytest.approx(straight)
    assert ca.counters["offboard_loss_tracked"] == 0
    # on a slow link every age carries its latency: others 1.2 s old (more than the 1 s
    # timeout) are still heard, and a peer silent 8 s is still the dead one
    slow = {2: dead, 3: report(-60.0, 100.0, t=6.8)}
    ca = _ca()
    th = {t.peer_id: t for t in ca.assess(own, slow, 8.0)}
    assert th[2].distance < straight - 30.0 and ca.counters["offboard_loss_tracked"] == 1
    # but one only a little staler than the others (a few lost frames) is not
    ca = _ca()
    ca.assess(own, {2: report(t=5.5), 3: report(-60.0, 100.0, t=6.8)}, 8.0)
    assert ca.counters["offboard_loss_tracked"] == 0
    # unknown autopilots, and own_plan, keep the straight track too
    th = {t.peer_id: t for t in _ca(known=False).assess(own, {2: dead, 3: live}, 8.0)}
    assert th[2].distance == pytest.approx(straight)
    ca = _ca()
    ca.offboard_losses = {2: OffboardLoss("own_plan")}
    th = {t.peer_id: t for t in ca.assess(own, {2: dead, 3: live}, 8.0)}
    assert th[2].distance == pytest.approx(straight)


def _own_output(ca: CollisionAvoidance, own: tuple[float, float, float, float],
                dead_report: LocalState, t: float) -> AvoidanceOutput:
    """Avoidance's output at ``t`` for own aircraft 1 (x, y, course, speed) wishing to fly
    north at 20 m/s, with peer 2 last heard at ``dead_report`` and peer 3 heard far ahead
    all along."""
    x, y, c, v = own
    state = LocalState(x, y, 100.0, v, c, 0.0, t)
    live = report(-40.0, 20.0 * t + 200.0, t=t)
    wish = Proposal(Mod.FORMATION, heading=0.0, altitude=100.0, speed=20.0, urgency=0.5)
    return ca.update(state, {2: dead_report, 3: live}, t, wish)


def _own_step(ca: CollisionAvoidance, own: tuple[float, float, float, float],
              dead_report: LocalState, t: float) -> tuple[float, float, float, float]:
    """One 0.1 s step of own aircraft 1 (:func:`_own_output`): it flies avoidance's
    proposal, if any, at the bank and speed-change limits."""
    return _fly_output(own, _own_output(ca, own, dead_report, t))


def _fly_output(own: tuple[float, float, float, float],
                out: AvoidanceOutput) -> tuple[float, float, float, float]:
    """Own aircraft 1 (x, y, course, speed) 0.1 s on, flying ``out``'s proposal (none:
    north at 20 m/s) at the bank and speed-change limits."""
    x, y, c, v = own
    heading = out.proposal.heading if out.proposal is not None else 0.0
    speed = out.proposal.speed if out.proposal is not None else 20.0
    assert heading is not None and speed is not None
    w = LIMITS.max_turn_rate(v)
    c += max(-w * 0.1, min(w * 0.1, wrap_pi(heading - c)))
    v += max(-0.1, min(0.1, speed - v))
    v = min(max(v, LIMITS.min_speed), LIMITS.max_speed)
    return x + v * math.sin(c) * 0.1, y + v * math.cos(c) * 0.1, c, v


def _closed_loop(known: bool, lag: float, wind: tuple[float, float]) -> float:
    """Own aircraft 1 flies its slot north, 80 m right of and 30 m behind follower 2, whose
    supervisor dies at 0 s: its autopilot loiters right-hand (the truth: the model flown
    with a roll-in ``lag`` and the wind). Peer 3 far ahead is heard all along. The closest
    approach between 1 and 2."""
    truth = OffboardTrack(report(0.0, 0.0), LOITER, LIMITS, lag)
    ca = _ca(known)
    x, y, c, v = 80.0, -30.0, 0.0, 20.0
    we, wn = wind
    closest = math.inf
    dead_report = report(0.0, 0.0)
    for k in range(1, 400):
        t = 0.1 * k
        truth.advance(t + 0.1, we, wn)
        p = truth.positions(np.array([t]))[0]
        closest = min(closest, math.hypot(p[0] - x, p[1] - y))
        x, y, c, v = _own_step(ca, (x, y, c, v), dead_report, t)
    return closest


@pytest.mark.parametrize("lag", [1.0, 1.75, 2.5])
@pytest.mark.parametrize("wind", [(0.0, 0.0), (5.0, 0.0), (0.0, -6.0)])
def test_a_neighbour_keeps_out_of_a_dead_followers_loiter(
        lag: float, wind: tuple[float, float]) -> None:
    """Tracked straight on, the loitering follower turns across the neighbour's path and
    passes inside its personal space; tracked along its loiter it is kept out of it."""
    assert _closed_loop(True, lag, wind) > PARAMS.personal_space


def _own_plan_turn(turn_after: float, right: bool) -> float:
    """Own aircraft 1 flies north 30 m right of follower 2, whose supervisor dies at 0 s and
    whose autopilot flies its own plan: straight on, then, ``turn_after`` s later, a turn at
    the bank limit onto its next leg, 90 deg to the ``right`` (across the own track) or to
    the left. Nobody knows that plan (no ``offboard_loss`` entry). Peer 3 far ahead is heard
    all along. The closest approach between 1 and 2."""
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    x, y, c, v = 30.0, 0.0, 0.0, 20.0
    px, py, pc = 0.0, 0.0, 0.0
    goal = math.pi / 2 if right else -math.pi / 2
    dead_report = report(0.0, 0.0)
    closest = math.inf
    w = LIMITS.max_turn_rate(20.0)
    for k in range(1, 300):
        t = 0.1 * k
        if t > turn_after:
            pc += max(-w * 0.1, min(w * 0.1, wrap_pi(goal - pc)))
        px += 20.0 * math.sin(pc) * 0.1
        py += 20.0 * math.cos(pc) * 0.1
        closest = min(closest, math.hypot(px - x, py - y))
        x, y, c, v = _own_step(ca, (x, y, c, v), dead_report, t)
    return closest


@pytest.mark.parametrize("turn_after", [2.5, 4.0, 6.0])
def test_a_dead_neighbour_turning_onto_its_own_next_leg_is_kept_clear_of(
        turn_after: float) -> None:
    """Its margin grows to everything its autopilot can have turned to since it took over
    (``fallback.reach_deviation``): the own aircraft keeps out of its emergency space when
    it turns across the own track, and is not pushed about when it turns away."""
    assert _own_plan_turn(turn_after, right=True) > PARAMS.emergency_space
    assert _own_plan_turn(turn_after, right=False) > PARAMS.personal_space


def test_without_the_reach_margin_a_dead_neighbour_turning_across_is_flown_into(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The same flight with only the straight line and its age margin: into emergency space
    (so the test above can fail)."""
    monkeypatch.setattr(resolution, "reach_deviation", lambda *a: 0.0)
    assert _own_plan_turn(4.0, right=True) < PARAMS.emergency_space


# ---------------------------------------------------------------------- the formation file


def _doc(loss: Any) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "name": "V", "has_leader": True,
        "drones": [
            {"name": "1", "personal_space": 20, "emergency_space": 10, "is_leader": True},
            {"name": "2", "personal_space": 20, "emergency_space": 10, "is_leader": False},
        ],
        "geometry": [{"drone_name": "2", "relative_to": "1", "distance": [0, 40, 40]}],
    }
    doc["drones"][1]["offboard_loss"] = loss
    return doc


def _problems(doc: dict[str, Any]) -> list[str]:
    with pytest.raises(FormationSpecError) as info:
        parse_formation(json.dumps(doc), "f.json")
    return info.value.problems


def test_offboard_loss_is_read_written_and_defaults() -> None:
    spec = parse_formation(json.dumps(_doc({"action": "loiter", "timeout_s": 3,
                                            "loiter_radius": 80, "loiter_direction": "ccw"})))
    lead, follower = spec.drones
    assert lead.offboard_loss is None
    assert follower.offboard_loss == OffboardLoss("loiter", 3.0, 80.0, -1)
    again = parse_formation(spec.to_json())
    assert again.drones[1].offboard_loss == follower.offboard_loss
    assert again.with_virtual_leader().drones[-1].offboard_loss == follower.offboard_loss
    plain = parse_formation(json.dumps(_doc({"action": "continue"})))
    assert plain.drones[1].offboard_loss == OffboardLoss("continue")
    feet = _doc({"action": "loiter", "loiter_radius": 500})
    feet["units"] = "ft"
    for d in feet["drones"]:
        d["personal_space"], d["emergency_space"] = 66, 33
    feet["geometry"][0]["distance"] = [0, 130, 130]
    loss = parse_formation(json.dumps(feet)).drones[1].offboard_loss
    assert loss is not None and loss.loiter_radius == pytest.approx(152.4)


@pytest.mark.parametrize("loss, problem", [
    ({"action": "land"}, "drones[1].offboard_loss.action: must be one of continue, loiter, "
                         "own_plan, got 'land'"),
    ({"action": "loiter", "timeout_s": 120}, "drones[1].offboard_loss.timeout_s: must be "
                                             "0.1..60 s, got 120"),
    ({"action": "loiter", "loiter_radius": 5}, "drones[1].offboard_loss.loiter_radius: must "
                                               "be 20..2000 m, got 5 m"),
    ({"action": "loiter", "loiter_direction": "left"},
     "drones[1].offboard_loss.loiter_direction: must be \"cw\" or \"ccw\", got 'left'"),
    ({"timeout_s": 1}, "drones[1].offboard_loss"),
    ({"action": "loiter", "speed": 3}, "drones[1].offboard_loss"),
    ("loiter", "drones[1].offboard_loss"),
])
def test_a_bad_offboard_loss_is_named(loss: Any, problem: str) -> None:
    probs = _problems(_doc(copy.deepcopy(loss)))
    assert len(probs) == 1, probs
    assert probs[0].startswith("f.json: ") and problem in probs[0], probs


@pytest.mark.parametrize("start", [(80.0, -30.0), (60.0, -10.0), (40.0, -40.0), (100.0, -50.0)])
def test_no_passing_side_is_held_against_a_loiter(start: tuple[float, float]) -> None:
    """A passing side is taken from a peer's velocity now; a loitering peer's turns round,
    so a side committed on it would make the escape chase it round (the bench's dead
    follower: proposals of 0, 340, 320 then 120 deg from one tick to the next). Against a
    peer tracked along its loiter no side is committed and the proposal does not swing."""
    ca = _ca()
    own = (start[0], start[1], 0.0, 20.0)
    dead_report = report(0.0, 0.0)
    last: float | None = None
    proposals = 0
    for k in range(1, 400):
        t = 0.1 * k
        out = _own_output(ca, own, dead_report, t)
        heading = out.proposal.heading if out.proposal is not None else None
        if heading is not None and out.threats[0].peer_id == 2 \
                and out.threats[0].zone.name != "FAR":
            proposals += 1
            assert not out.resolution.startswith("pass-"), (t, out.resolution)
            if last is not None:
                assert abs(wrap_pi(heading - last)) < math.radians(90.0), (t, heading, last)
        last = heading
        own = _fly_output(own, out)
    assert proposals > 10  # the loiter was a threat: the escape was exercised
    assert ca.counters["side_switches"] == 0
