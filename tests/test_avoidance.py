"""Collision avoidance: CPA geometry, zones, resolution, and closed-loop encounters.

The closed-loop tests fly two (or more) aircraft with a tiny kinematic integrator (10 Hz,
bank-limited turn rate, speed held in [min_speed, max_speed], rate-limited climb), each
running its own :class:`CollisionAvoidance` with its own id, and check the separation that
was actually flown.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import supervisor.avoidance.resolution as resolution
from supervisor.avoidance import (
    URGENCY,
    AvoidanceParams,
    CollisionAvoidance,
    Threat,
    cpa,
    cpa_many,
)
from supervisor.avoidance.fallback import LAGGING_S, lagging
from supervisor.errors import ConfigError
from supervisor.model import (
    AircraftLimits,
    LocalState,
    Mode,
    Module,
    Proposal,
    Zone,
    wrap_2pi,
    wrap_pi,
)
from supervisor.wind import Wind

LIMITS = AircraftLimits()
PARAMS = AvoidanceParams(personal_space=20.0, emergency_space=10.0)
NORTH, EAST, SOUTH, WEST = 0.0, math.pi / 2, math.pi, 3 * math.pi / 2


def st_(
    x: float, y: float, z: float = 100.0, v: float = 20.0, c: float = 0.0, **kw: float
) -> LocalState:
    return LocalState(
        x=x,
        y=y,
        z=z,
        ground_speed=v,
        course=c,
        vertical_speed=kw.get("vs", 0.0),
        t=kw.get("t", 0.0),
        turn_rate=kw.get("w", 0.0),
    )


def straight(heading: float, altitude: float = 100.0, speed: float = 20.0) -> Proposal:
    return Proposal(Module.FORMATION, heading=heading, altitude=altitude, speed=speed, urgency=0.5)


# ---------------------------------------------------------------------- CPA geometry


def test_cpa_head_on() -> None:
    t, d = cpa(st_(0, -300, c=NORTH), st_(0, 300, c=SOUTH))
    assert t == pytest.approx(15.0)
    assert d == pytest.approx(0.0, abs=1e-9)


def test_cpa_head_on_with_lateral_and_vertical_offset() -> None:
    t, d = cpa(st_(0, -300, c=NORTH), st_(30, 300, z=140, c=SOUTH))
    assert t == pytest.approx(15.0)
    assert d == pytest.approx(50.0)


def test_cpa_crossing_at_right_angles() -> None:
    t, d = cpa(st_(0, -300, c=NORTH), st_(-300, 0, c=EAST))
    assert t == pytest.approx(15.0)
    assert d == pytest.approx(0.0, abs=1e-9)
    # B 100 m late: at 15 s B is at (-100, 0) and A at (0, 0); true minimum is earlier.
    t, d = cpa(st_(0, -300, c=NORTH), st_(-400, 0, c=EAST))
    assert t == pytest.approx(17.5)
    assert d == pytest.approx(100 / math.sqrt(2))


def test_cpa_parallel_same_speed_is_now() -> None:
    t, d = cpa(st_(0, 0, c=EAST), st_(0, 50, c=EAST))
    assert t == 0.0
    assert d == pytest.approx(50.0)


def test_cpa_diverging_is_clamped_to_now() -> None:
    t, d = cpa(st_(0, 0, c=SOUTH), st_(0, 100, c=NORTH))
    assert t == 0.0
    assert d == pytest.approx(100.0)


def test_cpa_overtaking_and_vertical_convergence() -> None:
    t, d = cpa(st_(0, -100, v=28, c=NORTH), st_(0, 0, v=16, c=NORTH))
    assert t == pytest.approx(100 / 12)
    assert d == pytest.approx(0.0, abs=1e-9)
    # Same horizontal point, climbing into a peer 30 m above at 3 m/s.
    t, d = cpa(st_(0, 0, v=20, c=NORTH, vs=3.0), st_(0, 0, z=130, v=20, c=NORTH))
    assert t == pytest.approx(10.0)
    assert d == pytest.approx(0.0, abs=1e-9)


finite = st.floats(-2000, 2000, allow_nan=False)
states = st.builds(
    LocalState,
    x=finite,
    y=finite,
    z=st.floats(0, 500),
    ground_speed=st.floats(0, 40),
    course=st.floats(0, 2 * math.pi, exclude_max=True),
    vertical_speed=st.floats(-5, 5),
    t=st.just(0.0),
)


@settings(max_examples=200, deadline=None)
@given(own=states, others=st.lists(states, min_size=1, max_size=12))
def test_cpa_many_agrees_with_cpa_and_is_the_minimum(
    own: LocalState, others: list[LocalState]
) -> None:
    tv, dv = cpa_many(own, others)
    for i, other in enumerate(others):
        t, d = cpa(own, other)
        assert tv[i] == pytest.approx(t, rel=1e-9, abs=1e-6)
        assert dv[i] == pytest.approx(d, rel=1e-9, abs=1e-6)
        assert t >= 0.0
        # No sampled future instant is closer than the CPA (it is the minimum).
        for s in (0.0, 0.5 * t, t + 1.0, 2.0 * t + 5.0):
            a, b = own.predict(s), other.predict(s)
            assert math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)) >= d - 1e-6 * (1 + d)
        # Symmetric.
        t2, d2 = cpa(other, own)
        assert (t2, d2) == pytest.approx((t, d), rel=1e-9, abs=1e-9)


# ---------------------------------------------------------------------- parameters


@pytest.mark.parametrize(
    ("kwargs", "field_name"),
    [
        ({"personal_space": 10.0, "emergency_space": 10.0}, "emergency_space"),
        ({"personal_space": 20.0, "emergency_space": -1.0}, "emergency_space"),
        ({"personal_space": math.nan, "emergency_space": 5.0}, "personal_space"),
        ({"personal_space": 20.0, "emergency_space": 10.0, "horizon_s": 0.0}, "horizon_s"),
        (
            {"personal_space": 20.0, "emergency_space": 10.0, "vertical_separation": 8.0},
            "vertical_separation",
        ),
        (
            {"personal_space": 20.0, "emergency_space": 10.0, "synchronization_space": 15.0},
            "synchronization_space",
        ),
        ({"personal_space": 20.0, "emergency_space": 10.0, "speed_samples": 1}, "speed_samples"),
        ({"personal_space": 20.0, "emergency_space": 10.0, "commit_s": "3"}, "commit_s"),
        (
            {"personal_space": 20.0, "emergency_space": 10.0, "turn_rate_fraction": 1.5},
            "turn_rate_fraction",
        ),
    ],
)
def test_params_are_validated_with_the_field_named(kwargs: dict, field_name: str) -> None:
    with pytest.raises(ConfigError, match=rf"avoidance\.{field_name}: "):
        AvoidanceParams(**kwargs)


def test_params_from_mapping() -> None:
    p = AvoidanceParams.from_mapping(
        {"personal_space": 25, "emergency_space": 12, "heading_step_deg": 5}, source="sup.toml"
    )
    assert p.heading_step == pytest.approx(math.radians(5))
    assert p.watch_space == 75.0
    assert p.detach_separation == 25.0
    with pytest.raises(ConfigError, match=r"sup\.toml: unknown key 'personal'"):
        AvoidanceParams.from_mapping({"personal": 1, "emergency_space": 1}, source="sup.toml")
    with pytest.raises(ConfigError, match=r"sup\.toml: missing key 'emergency_space'"):
        AvoidanceParams.from_mapping({"personal_space": 20}, source="sup.toml")
    with pytest.raises(ConfigError, match=r"sup\.toml\.emergency_space: must be smaller"):
        AvoidanceParams.from_mapping(
            {"personal_space": 20, "emergency_space": 30}, source="sup.toml"
        )


def test_constructor_rejects_bad_id() -> None:
    with pytest.raises(ConfigError, match="own id"):
        CollisionAvoidance("1", LIMITS, PARAMS)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- zones


def zone_of(own: LocalState, peer: LocalState, now: float = 0.0, extra: float = 0.0) -> Threat:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    (threat,) = ca.assess(own, {2: peer}, now, extra_margin=extra)
    return threat


@pytest.mark.parametrize(
    ("peer", "zone"),
    [
        (st_(0, 8, c=NORTH), Zone.EMERGENCY),
        (st_(0, 15, c=NORTH), Zone.PERSONAL),
        (st_(40, 0, c=NORTH), Zone.SYNCHRONIZATION),  # parallel, watched (< 60 m)
        (st_(100, 0, c=NORTH), Zone.FAR),
        (st_(0, 300, c=SOUTH), Zone.PERSONAL),  # collision course, CPA in 7.5 s
        (st_(0, 100, c=SOUTH), Zone.EMERGENCY),  # collision course, CPA in 2.5 s
        (st_(0, 500, c=SOUTH), Zone.FAR),  # collision course beyond the 10 s horizon
        (st_(30, 300, c=SOUTH), Zone.FAR),  # passes 30 m abeam: no conflict
        (st_(0, 8, z=130, c=NORTH), Zone.SYNCHRONIZATION),  # 30 m above: spheres are 3D
    ],
)
def test_zone_classification(peer: LocalState, zone: Zone) -> None:
    assert zone_of(st_(0, 0, c=NORTH), peer).zone is zone


def test_data_age_projects_and_grows_margin() -> None:
    own = st_(0, 0, c=NORTH, t=10.0)
    # Peer's data is 3 s old: it was at 100 m heading south, so it is at 40 m now.
    th = zone_of(own, st_(0, 100, c=SOUTH, t=7.0), now=10.0)
    assert th.age == pytest.approx(3.0)
    assert th.distance == pytest.approx(40.0)
    assert th.tcpa == pytest.approx(1.0)
    # A parallel peer 30 m abeam is out of personal space on fresh data, inside it on 3 s
    # old data (margin 3 s x 5 m/s).
    assert zone_of(own, st_(30, 0, c=NORTH, t=10.0), now=10.0).zone is Zone.SYNCHRONIZATION
    assert zone_of(own, st_(30, -60, c=NORTH, t=7.0), now=10.0).zone is Zone.PERSONAL
    # A turning peer is dead-reckoned on its turn for peer_turn_extrapolation_s of its age:
    # with that long enough, a quarter circle of radius 60 m around (0, -100) ends at
    # (0, -40); with the default (0 s) it is assumed straight, at (-60, -100 + 94.2).
    w = 20.0 / 60.0
    t_turn = (math.pi / 2) / w
    peer = st_(-60, -100, c=NORTH, w=w, t=10.0 - t_turn)
    ca = CollisionAvoidance(1, LIMITS, replace(PARAMS, peer_turn_extrapolation_s=10.0))
    (th,) = ca.assess(own, {2: peer}, 10.0)
    assert th.horizontal_distance == pytest.approx(40.0, rel=1e-6)
    # a capped extrapolation still reports (and margins) the data's full age
    ca = CollisionAvoidance(1, LIMITS, replace(PARAMS, peer_turn_extrapolation_s=1.0))
    (th,) = ca.assess(own, {2: peer}, 10.0)
    assert th.age == pytest.approx(t_turn)
    th = zone_of(own, peer, now=10.0)
    assert th.horizontal_distance == pytest.approx(math.hypot(60.0, 100.0 - 20.0 * t_turn))
    # ... and a turn shorter than the cap is extrapolated in full
    ca = CollisionAvoidance(1, LIMITS, replace(PARAMS, peer_turn_extrapolation_s=1.0))
    (th,) = ca.assess(own, {2: st_(-60, -100, c=NORTH, w=w, t=9.5)}, 10.0)
    expect = st_(-60, -100, c=NORTH, w=w, t=9.5).predict(10.0)
    assert th.horizontal_distance == pytest.approx(math.hypot(expect.x, expect.y))
    # Extra margin from the caller also grows the spheres.
    assert zone_of(own, st_(30, 0, c=NORTH, t=10.0), now=10.0, extra=15.0).zone is Zone.PERSONAL


def test_threats_are_sorted_worst_first_and_skip_bad_peers() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    peers = {
        1: st_(0, 1, c=NORTH),  # own id: ignored
        2: st_(100, 0, c=NORTH),
        3: st_(0, 15, c=NORTH),
        4: st_(math.nan, 0, c=NORTH),
        5: st_(0, -8, c=NORTH),
    }
    threats = ca.assess(st_(0, 0, c=NORTH), peers, 0.0)
    assert [t.peer_id for t in threats] == [5, 3, 2]
    assert [t.zone for t in threats] == [Zone.EMERGENCY, Zone.PERSONAL, Zone.FAR]
    assert ca.counters["rejected_peer"] == 1


@settings(max_examples=60, deadline=None)
@given(
    own=states,
    peers=st.lists(
        st.tuples(
            st.floats(-150, 150),
            st.floats(-150, 150),
            st.floats(50, 150),
            st.floats(15, 28),
            st.floats(0, 6.28),
            st.floats(-0.3, 0.3),
            st.floats(0, 3),
        ),
        min_size=9,
        max_size=20,
    ),
)
def test_scalar_and_vector_assessment_agree(
    own: LocalState, peers: list[tuple[float, ...]], monkeypatch_module: pytest.MonkeyPatch
) -> None:
    own = st_(own.x / 20, own.y / 20, own.z, v=20, c=own.course, t=10.0)
    table = {
        i + 2: st_(own.x + x, own.y + y, z, v=v, c=c, w=w, t=10.0 - age)
        for i, (x, y, z, v, c, w, age) in enumerate(peers)
    }
    vector = CollisionAvoidance(1, LIMITS, PARAMS).assess(own, table, 10.0)
    monkeypatch_module.setattr(resolution, "VECTOR_THRESHOLD", 1000)
    scalar = CollisionAvoidance(1, LIMITS, PARAMS).assess(own, table, 10.0)
    monkeypatch_module.undo()
    assert [t.peer_id for t in vector] == [t.peer_id for t in scalar]
    for a, b in zip(vector, scalar, strict=True):
        assert a.zone is b.zone
        for name in ("distance", "horizontal_distance", "vertical_distance", "tcpa", "dcpa", "age"):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-7, abs=1e-6)


@pytest.fixture(scope="module")
def monkeypatch_module() -> Iterable[pytest.MonkeyPatch]:
    mp = pytest.MonkeyPatch()
    yield mp
    mp.undo()


# ---------------------------------------------------------------------- single-tick behaviour


def test_no_opinion_when_clear_and_urgency_by_zone() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    own = st_(0, 0, c=NORTH)
    out = ca.update(own, {2: st_(40, 0, c=NORTH)}, 0.0, straight(NORTH))
    assert out.proposal is None and out.resolution == "clear"
    assert out.worst_zone is Zone.SYNCHRONIZATION
    out = ca.update(own, {2: st_(0, 15, c=NORTH)}, 0.1, straight(NORTH))
    assert out.proposal is not None and out.proposal.urgency == URGENCY[Zone.PERSONAL] == 0.5
    assert out.proposal.source is Module.COLLISION_AVOIDANCE
    assert out.proposal.mode is Mode.COLLISION_AVOIDANCE
    out = ca.update(own, {2: st_(0, 8, c=NORTH)}, 0.2, straight(NORTH))
    assert out.proposal is not None and out.proposal.urgency == 1.0
    assert out.worst_zone is Zone.EMERGENCY
    assert "peer 2" in out.proposal.reason


def test_invalid_own_state_gives_no_opinion_and_is_counted() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    out = ca.update(st_(0, math.inf, c=NORTH), {2: st_(0, 8, c=NORTH)}, 0.0)
    assert out.proposal is None and out.resolution == "invalid-own-state"
    assert ca.counters["rejected_own"] == 1


def test_preferred_heading_into_emergency_space_is_overridden() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    own = st_(0, 0, c=NORTH)
    peer = st_(0, 14, v=16, c=NORTH)  # slower, just ahead: the formation wants to ram it
    wish = straight(NORTH, speed=LIMITS.max_speed)
    out = ca.update(own, {2: peer}, 0.0, wish)
    p = out.proposal
    assert p is not None
    assert abs(wrap_pi(p.heading - NORTH)) >= math.radians(20) or p.speed < 16.0  # type: ignore[operator]
    assert out.predicted_separation > PARAMS.emergency_space


def test_vertical_detach_lower_id_climbs_higher_id_descends() -> None:
    own, peer = st_(0, 0, c=NORTH), st_(0, 5, c=NORTH)
    low = CollisionAvoidance(1, LIMITS, PARAMS).update(own, {2: peer}, 0.0, straight(NORTH))
    high = CollisionAvoidance(2, LIMITS, PARAMS).update(peer, {1: own}, 0.0, straight(NORTH))
    assert low.proposal is not None and high.proposal is not None
    assert low.proposal.altitude is not None and high.proposal.altitude is not None
    assert low.proposal.altitude > own.z and "+climb" in low.resolution
    assert high.proposal.altitude < peer.z and "+descend" in high.resolution
    # Within climb/sink ability over the horizon.
    assert low.proposal.altitude <= own.z + LIMITS.max_climb_rate * PARAMS.horizon_s
    assert high.proposal.altitude >= peer.z - LIMITS.max_sink_rate * PARAMS.horizon_s


def test_vertical_detach_follows_geometry_when_clearly_stacked() -> None:
    # Lower id is 6 m BELOW its peer (beyond the co-altitude band): it descends, peer climbs.
    own, peer = st_(0, 0, z=100, c=NORTH), st_(0, 4, z=106, c=NORTH)
    low = CollisionAvoidance(1, LIMITS, PARAMS).update(own, {2: peer}, 0.0)
    high = CollisionAvoidance(2, LIMITS, PARAMS).update(peer, {1: own}, 0.0)
    assert low.proposal is not None and high.proposal is not None
    assert low.proposal.altitude < own.z  # type: ignore[operator]
    assert high.proposal.altitude > peer.z  # type: ignore[operator]


def test_min_altitude_floor_is_respected() -> None:
    params = AvoidanceParams(personal_space=20.0, emergency_space=10.0, min_altitude=95.0)
    high = CollisionAvoidance(2, LIMITS, params).update(
        st_(0, 5, c=NORTH), {1: st_(0, 0, c=NORTH)}, 0.0
    )
    assert high.proposal is not None and high.proposal.altitude == pytest.approx(95.0)


def test_personal_space_does_not_close_vertically() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    own, peer = st_(0, 0, z=100, c=NORTH), st_(0, 12, z=110, c=NORTH)
    out = ca.update(own, {2: peer}, 0.0, straight(NORTH, altitude=110.0))
    assert out.worst_zone is Zone.PERSONAL
    assert out.proposal is not None and out.proposal.altitude == 100.0
    out = ca.update(own, {2: peer}, 0.1, straight(NORTH, altitude=90.0))
    assert out.proposal is not None and out.proposal.altitude == 90.0


@settings(max_examples=80, deadline=None)
@given(
    own_speed=st.floats(0, 40),
    own_course=st.floats(0, 6.283),
    peers=st.lists(
        st.tuples(
            st.floats(-40, 40),
            st.floats(-40, 40),
            st.floats(-15, 15),
            st.floats(0, 35),
            st.floats(0, 6.283),
        ),
        min_size=1,
        max_size=6,
    ),
    pref_heading=st.one_of(st.none(), st.floats(-10, 10)),
    pref_speed=st.one_of(st.none(), st.floats(0, 60), st.just(math.nan)),
)
def test_proposals_are_always_flyable(
    own_speed: float,
    own_course: float,
    peers: list[tuple[float, float, float, float, float]],
    pref_heading: float | None,
    pref_speed: float | None,
) -> None:
    ca = CollisionAvoidance(3, LIMITS, PARAMS)
    own = st_(0, 0, v=own_speed, c=own_course)
    table = {10 + i: st_(x, y, 100 + z, v=v, c=c) for i, (x, y, z, v, c) in enumerate(peers)}
    pref = Proposal(Module.FORMATION, heading=pref_heading, speed=pref_speed, altitude=100.0)
    for k in range(3):
        out = ca.update(own, table, 0.1 * k, pref)
        if out.proposal is None:
            assert out.worst_zone not in (Zone.EMERGENCY, Zone.PERSONAL)
            continue
        p = out.proposal
        assert p.heading is not None and math.isfinite(p.heading) and 0 <= p.heading < 2 * math.pi
        assert p.speed is not None and LIMITS.min_speed <= p.speed <= LIMITS.max_speed
        assert p.altitude is not None and math.isfinite(p.altitude)
        assert abs(p.altitude - own.z) <= 3.0 * PARAMS.horizon_s + 1e-9
        assert abs(wrap_pi(p.heading - own.course)) <= PARAMS.max_heading_offset + 1e-9 or (
            pref_heading is not None and p.heading == pytest.approx(wrap_2pi(pref_heading))
        )


def test_committed_side_is_held_against_a_small_change() -> None:
    own = st_(0, 0, c=NORTH)
    # A station-keeping peer 15 m ahead, slightly left: pass it on the right.
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    assert ca.update(own, {2: st_(-2, 15, c=NORTH)}, 0.0, straight(NORTH)).resolution == (
        "pass-right"
    )
    # It drifts to slightly right: on its own, passing left would now be better...
    moved = {2: st_(2, 15, c=NORTH, t=0.1)}
    assert (
        CollisionAvoidance(1, LIMITS, PARAMS).update(own, moved, 0.1, straight(NORTH)).resolution
        == "pass-left"
    )
    # ...but the committed side is held.
    assert ca.update(own, moved, 0.1, straight(NORTH)).resolution == "pass-right"
    assert ca.counters["side_switches"] == 0
    # After commit_s without confirmation the commitment expires.
    later = {2: st_(2, 15, c=NORTH, t=10.0)}
    assert ca.update(st_(0, 0, c=NORTH, t=5.0), {}, 5.0).resolution == "clear"
    own_later = st_(0, 0, c=NORTH, t=10.0)
    assert ca.update(own_later, later, 10.0, straight(NORTH)).resolution == "pass-left"


def test_head_on_tie_break_passes_right() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    out = ca.update(st_(0, -150, c=NORTH), {2: st_(0, 150, c=SOUTH)}, 0.0, straight(NORTH))
    assert out.resolution == "pass-right"
    assert out.proposal is not None and out.proposal.heading is not None
    assert 0 < wrap_pi(out.proposal.heading) < math.pi / 2


def test_commitment_yields_when_it_would_enter_emergency_space() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    own = st_(0, -150, c=NORTH)
    assert ca.update(own, {2: st_(0, 150, c=SOUTH)}, 0.0).resolution == "pass-right"
    # A column of aircraft 12 m to the right: holding the side would fly into them.
    crowd = {10 + k: st_(12, -150 + 15 * k, c=NORTH, t=0.1) for k in range(8)}
    crowd[2] = st_(0, 140, c=SOUTH, t=0.1)
    out = ca.update(own, crowd, 0.1)
    assert out.proposal is not None
    assert wrap_pi(out.proposal.heading - NORTH) < 0  # type: ignore[operator]  # turns left
    assert ca.counters["side_switches"] >= 1
    assert out.predicted_separation > PARAMS.emergency_space


# ---------------------------------------------------------------------- closed loop


@dataclass
class Aircraft:
    """Point-mass fixed wing: first-order heading/altitude tracking within the limits."""

    id: int
    x: float
    y: float
    z: float
    v: float
    c: float
    vs: float = 0.0
    w: float = 0.0

    def state(self, t: float) -> LocalState:
        return LocalState(self.x, self.y, self.z, self.v, self.c, self.vs, t, self.w)

    def step(self, p: Proposal, dt: float) -> None:
        assert p.heading is not None and p.speed is not None and p.altitude is not None
        w_max = LIMITS.max_turn_rate(self.v)
        self.w = max(-w_max, min(w_max, wrap_pi(p.heading - self.c)))
        self.v += max(-dt, min(dt, p.speed - self.v))  # 1 m/s^2
        self.v = min(max(self.v, LIMITS.min_speed), LIMITS.max_speed)
        self.vs = max(
            -LIMITS.max_sink_rate, min(LIMITS.max_climb_rate, 0.5 * (p.altitude - self.z))
        )
        self.c = wrap_2pi(self.c + self.w * dt)
        self.x += self.v * math.sin(self.c) * dt
        self.y += self.v * math.cos(self.c) * dt
        self.z += self.vs * dt


Wish = Proposal | Callable[[Aircraft, float], Proposal]


@dataclass
class Run:
    min_distance: float
    final_distance: float
    avoiders: dict[int, CollisionAvoidance]
    labels: dict[int, list[str]] = field(default_factory=dict)
    path: dict[int, list[tuple[float, float, float]]] = field(default_factory=dict)


def fly(
    aircraft: list[Aircraft],
    wishes: dict[int, Wish],
    seconds: float = 40.0,
    delay: float = 0.0,
    avoiding: set[int] | None = None,
    dt: float = 0.1,
    params: AvoidanceParams = PARAMS,
) -> Run:
    """Fly everyone at 10 Hz; peers see each other's states ``delay`` seconds late."""
    avoiders = {a.id: CollisionAvoidance(a.id, LIMITS, params) for a in aircraft}
    avoiding = set(avoiders) if avoiding is None else avoiding
    history: list[dict[int, LocalState]] = []
    lag = round(delay / dt)
    run = Run(
        math.inf, math.inf, avoiders, {a.id: [] for a in aircraft}, {a.id: [] for a in aircraft}
    )
    for k in range(round(seconds / dt)):
        t = k * dt
        history.append({a.id: a.state(t) for a in aircraft})
        seen = history[max(0, len(history) - 1 - lag)]
        chosen: dict[int, Proposal] = {}
        for a in aircraft:
            wish = wishes[a.id]
            pref = wish(a, t) if callable(wish) else wish
            chosen[a.id] = pref
            if a.id in avoiding:
                peers = {i: s for i, s in seen.items() if i != a.id}
                out = avoiders[a.id].update(a.state(t), peers, t, pref)
                run.labels[a.id].append(out.resolution)
                if out.proposal is not None:
                    p = out.proposal
                    chosen[a.id] = Proposal(
                        p.source,
                        p.heading,
                        p.altitude if p.altitude is not None else pref.altitude,
                        p.speed,
                        p.urgency,
                    )
        for a in aircraft:
            a.step(chosen[a.id], dt)
            run.path[a.id].append((a.x, a.y, a.z))
        for i, a in enumerate(aircraft):
            for b in aircraft[i + 1 :]:
                d = math.dist((a.x, a.y, a.z), (b.x, b.y, b.z))
                run.min_distance = min(run.min_distance, d)
                run.final_distance = d
    return run


def side_changes(labels: list[str]) -> int:
    sides = [s.split("+")[0] for s in labels if s.startswith("pass-")]
    return sum(1 for a, b in itertools.pairwise(sides) if a != b)


def head_on(id_a: int = 1, id_b: int = 2, offset: float = 0.0) -> tuple[list[Aircraft], dict]:
    a = Aircraft(id_a, offset, -300, 100, 20, NORTH)
    b = Aircraft(id_b, 0, 300, 100, 20, SOUTH)
    return [a, b], {id_a: straight(NORTH), id_b: straight(SOUTH)}


@pytest.mark.parametrize(("id_a", "id_b", "offset"), [(1, 2, 0.0), (7, 2, 0.0), (1, 2, 3.0)])
def test_two_followers_converging_head_on(id_a: int, id_b: int, offset: float) -> None:
    run = fly(*head_on(id_a, id_b, offset))
    assert run.min_distance > PARAMS.emergency_space
    assert run.min_distance > 0.75 * PARAMS.personal_space
    for ca in run.avoiders.values():
        assert ca.counters["personal_ticks"] > 0  # it did act
        assert ca.counters["side_switches"] == 0
    for labels in run.labels.values():
        assert side_changes(labels) == 0


def test_symmetric_head_on_does_not_mirror() -> None:
    """Mirror-image states (only the ids differ): both turn right and pass port to port."""
    run = fly(*head_on())
    (a_path, b_path) = run.path[1], run.path[2]
    closest = min(range(len(a_path)), key=lambda k: math.dist(a_path[k], b_path[k]))
    assert a_path[closest][0] > 5.0  # northbound aircraft moved east (its right)
    assert b_path[closest][0] < -5.0  # southbound aircraft moved west (its right)
    assert all(s in ("clear", "pass-right") for labels in run.labels.values() for s in labels)


def test_identical_states_split_by_id() -> None:
    """Degenerate: same position and velocity; the ids alone must separate them."""
    a = Aircraft(1, 0, 0, 100, 20, NORTH)
    b = Aircraft(2, 0, 0, 100, 20, NORTH)
    run = fly([a, b], {1: straight(NORTH), 2: straight(NORTH)}, seconds=15.0)
    assert run.final_distance > PARAMS.personal_space
    assert run.labels[1][0] == "turn-right+climb"
    assert run.labels[2][0] == "turn-left+descend"
    assert a.x > b.x
    assert max(p[2] for p in run.path[1]) > max(p[2] for p in run.path[2])


def test_crossing_at_right_angles() -> None:
    a = Aircraft(1, 0, -300, 100, 20, NORTH)
    b = Aircraft(2, -300, 0, 100, 20, EAST)
    run = fly([a, b], {1: straight(NORTH), 2: straight(EAST)})
    assert run.min_distance > 0.75 * PARAMS.personal_space
    assert all(side_changes(labels) == 0 for labels in run.labels.values())


@pytest.mark.parametrize("cooperative", [True, False])
def test_overtaking(cooperative: bool) -> None:
    fast = Aircraft(1, 0, -200, 100, 28, NORTH)
    slow = Aircraft(2, 0, 0, 100, 16, NORTH)
    run = fly(
        [fast, slow],
        {1: straight(NORTH, speed=28), 2: straight(NORTH, speed=16)},
        seconds=60.0,
        avoiding=None if cooperative else {1},
    )
    assert run.min_distance > 0.75 * PARAMS.personal_space
    assert fast.y > slow.y + 50  # it did get past
    assert side_changes(run.labels[1]) == 0


def test_head_on_against_a_non_cooperative_peer() -> None:
    aircraft, wishes = head_on()
    run = fly(aircraft, wishes, avoiding={1})
    assert run.min_distance > 0.75 * PARAMS.personal_space


@pytest.mark.parametrize("geometry", ["head-on", "crossing"])
def test_three_second_old_data(geometry: str) -> None:
    if geometry == "head-on":
        aircraft, wishes = head_on()
    else:
        aircraft = [Aircraft(1, 0, -300, 100, 20, NORTH), Aircraft(2, -300, 0, 100, 20, EAST)]
        wishes = {1: straight(NORTH), 2: straight(EAST)}
    run = fly(aircraft, wishes, delay=3.0)
    assert run.min_distance > PARAMS.personal_space
    for ca in run.avoiders.values():
        assert ca.counters["side_switches"] <= 1


def slot_wish(peer: Aircraft, cross: float, along: float) -> Callable[[Aircraft, float], Proposal]:
    """A formation controller whose slot (in ``peer``'s frame) lies in its emergency space."""

    def wish(me: Aircraft, t: float) -> Proposal:
        c = peer.c
        sx = peer.x + cross * math.cos(c) + along * math.sin(c)
        sy = peer.y - cross * math.sin(c) + along * math.cos(c)
        aim_x, aim_y = sx + 40 * math.sin(c), sy + 40 * math.cos(c)
        behind = (sx - me.x) * math.sin(c) + (sy - me.y) * math.cos(c)
        speed = min(max(peer.v + 0.3 * behind, LIMITS.min_speed), LIMITS.max_speed)
        heading = wrap_2pi(math.atan2(aim_x - me.x, aim_y - me.y))
        return Proposal(Module.FORMATION, heading=heading, altitude=peer.z, speed=speed)

    return wish


@pytest.mark.parametrize(
    ("cross", "along", "cooperative", "delay"),
    [
        (5.0, 0.0, False, 0.0),
        (0.0, 0.0, False, 0.0),
        (5.0, 0.0, True, 0.0),
        (3.0, -2.0, False, 3.0),
    ],
)
def test_slot_inside_a_peers_emergency_space(
    cross: float, along: float, cooperative: bool, delay: float
) -> None:
    peer = Aircraft(2, 0, 0, 100, 20, NORTH)
    me = Aircraft(1, 30, -100, 100, 20, NORTH)
    run = fly(
        [me, peer],
        {1: slot_wish(peer, cross, along), 2: straight(NORTH)},
        seconds=90.0,
        delay=delay,
        avoiding={1, 2} if cooperative else {1},
    )
    assert run.min_distance > PARAMS.emergency_space
    # It still flies formation as close as allowed: ends up near the edge of personal space.
    assert run.final_distance < 2.0 * (PARAMS.personal_space + 5.0 * delay)
    assert side_changes(run.labels[1]) <= 1


@pytest.mark.xfail(strict=True, reason="known limitation (docs/collision-avoidance.md, Data "
                   "age): both aircraft manoeuvring on 3 s old data with the supervisor's age "
                   "margin of 1.5 m/s come to 4.7 m, inside emergency space")
def test_slot_in_emergency_space_both_avoiding_on_old_data_with_the_supervisors_margin(
) -> None:
    from supervisor.formation.margins import AGE_MARGIN_PER_S

    params = AvoidanceParams(personal_space=20.0, emergency_space=10.0,
                             margin_per_second_of_age=AGE_MARGIN_PER_S)
    peer = Aircraft(2, 0, 0, 100, 20, NORTH)
    me = Aircraft(1, 30, -100, 100, 20, NORTH)
    run = fly([me, peer], {1: slot_wish(peer, 5.0, 0.0), 2: straight(NORTH)}, seconds=90.0,
              delay=3.0, avoiding={1, 2}, params=params)
    assert run.min_distance > params.emergency_space


def test_several_aircraft_converging_on_one_point() -> None:
    """Six aircraft on a circle, all aimed at its centre (each its own id)."""
    aircraft = []
    wishes: dict[int, Wish] = {}
    for i in range(6):
        bearing = 2 * math.pi * i / 6
        course = wrap_2pi(bearing + math.pi)
        aircraft.append(
            Aircraft(i + 1, 300 * math.sin(bearing), 300 * math.cos(bearing), 100, 20, course)
        )
        wishes[i + 1] = straight(course)
    run = fly(aircraft, wishes, seconds=40.0)
    assert run.min_distance > PARAMS.emergency_space


def test_outputs_are_deterministic() -> None:
    first = fly(*head_on(offset=1.0), seconds=20.0)
    second = fly(*head_on(offset=1.0), seconds=20.0)
    assert first.path == second.path
    assert np.isfinite(first.min_distance)


def test_give_way_peers_are_only_watched_until_an_emergency() -> None:
    """A formation leader leaves personal-space conflicts to its followers (they give way),
    and still reacts in emergency space."""
    own = st_(0, 0, c=NORTH)
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    ca.give_way = frozenset({2})
    assert zone_of(own, st_(0, 15, c=NORTH)).zone is Zone.PERSONAL
    (th,) = ca.assess(own, {2: st_(0, 15, c=NORTH)}, 0.0)
    assert th.zone is Zone.SYNCHRONIZATION
    assert ca.update(own, {2: st_(0, 15, c=NORTH)}, 0.0).proposal is None
    (th,) = ca.assess(own, {2: st_(0, 8, c=NORTH)}, 0.0)
    assert th.zone is Zone.EMERGENCY
    assert ca.update(own, {2: st_(0, 8, c=NORTH)}, 0.0).proposal is not None
    # any other peer still counts in full
    (th,) = ca.assess(own, {3: st_(0, 15, c=NORTH)}, 0.0)
    assert th.zone is Zone.PERSONAL


def test_near_miss_far_ahead_is_watched_but_a_collision_course_is_a_threat() -> None:
    own = st_(0, 0, c=NORTH)
    # converging from ahead-right, passing 15 m off (inside personal space) in 7.5 s
    near_miss = st_(15, 300, c=SOUTH)
    th = zone_of(own, near_miss)
    assert th.tcpa == pytest.approx(7.5) and th.dcpa == pytest.approx(15.0)
    assert th.zone is Zone.SYNCHRONIZATION or th.zone is Zone.FAR
    # the same near miss within personal_horizon_s is a threat
    assert zone_of(own, st_(15, 160, c=SOUTH)).zone is Zone.PERSONAL
    # and with a longer personal horizon it is one already at 7.5 s
    ca = CollisionAvoidance(1, LIMITS, replace(PARAMS, personal_horizon_s=10.0))
    (th,) = ca.assess(own, {2: near_miss}, 0.0)
    assert th.zone is Zone.PERSONAL
    # head-on collision course at 7.5 s: a threat within the full horizon
    assert zone_of(own, st_(0, 300, c=SOUTH)).zone is Zone.PERSONAL


def test_personal_horizon_is_checked() -> None:
    with pytest.raises(ConfigError, match="personal_horizon_s"):
        AvoidanceParams(personal_space=20.0, emergency_space=10.0, personal_horizon_s=12.0)
    with pytest.raises(ConfigError, match="personal_horizon_s"):
        AvoidanceParams(personal_space=20.0, emergency_space=10.0, personal_horizon_s=1.0)


def test_hysteresis_holds_an_encounter_but_does_not_latch_a_slot_neighbour() -> None:
    """After a brief intrusion a side is committed and the peer stays a threat until its miss
    clears personal space by 25 %, but only in an encounter: a slot neighbour keeping station
    24 m away (inside 1.25 x 20 m) must not stay a threat for ever (bench: V at 25 m with
    avoidance active half the time)."""
    own = st_(0, 0, c=NORTH)
    # station keeping: 0.5 m/s of relative drift, the closest point 0.4 s ahead
    for peer_now, expect in (
        (st_(-24.0, -0.2, v=20.5, c=NORTH), Zone.SYNCHRONIZATION),
        # an encounter: head-on at 40 m/s relative, predicted to miss by 24 m in 2 s
        (st_(-24.0, 80.0, v=20.0, c=SOUTH), Zone.PERSONAL),
    ):
        ca = CollisionAvoidance(1, LIMITS, PARAMS)
        intrusion = replace(peer_now, x=-17.0)
        assert ca.update(own, {2: intrusion}, 0.0).proposal is not None  # side committed
        (th,) = ca.assess(own, {2: peer_now}, 0.0)
        assert PARAMS.personal_space < th.dcpa < resolution._CLEAR_FACTOR * PARAMS.personal_space
        assert th.tcpa <= PARAMS.personal_horizon_s
        assert th.zone is expect
        fresh = CollisionAvoidance(1, LIMITS, PARAMS)  # without a commitment: watched
        (th,) = fresh.assess(own, {2: peer_now}, 0.0)
        assert th.zone not in URGENCY


# ---------------------------------------------------------------------- wind


def test_per_heading_bounds_are_ground_speed_bounds() -> None:
    from supervisor.wind import ground_speed_bounds

    heads = np.linspace(0.0, 2 * math.pi, 37)
    for wind in (None, Wind(0.0, -8.0), Wind(5.0, -6.0), Wind(-20.0, 3.0)):
        lo, hi = resolution._ground_bounds(heads, wind, LIMITS)
        for h, a, b in zip(heads, lo, hi, strict=True):
            assert (a, b) == pytest.approx(ground_speed_bounds(float(h), wind, LIMITS), abs=1e-9)


def _side_threat_tick(wind: Wind | None, pref_speed: float) -> Proposal:
    """A peer keeping station 15 m abeam (personal space): the resolution runs; the
    formation wants ``pref_speed`` over the ground, straight north."""
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    gs = 20.0 if wind is None else 20.0 + wind.north
    own = st_(0, 0, v=gs, c=NORTH)
    peer = st_(-15, 0, v=gs, c=NORTH)
    out = ca.update(own, {2: peer}, 0.0, straight(NORTH, speed=pref_speed), wind=wind)
    assert out.proposal is not None and out.proposal.speed is not None
    return out.proposal


def test_tailwind_escape_flies_ground_speeds_above_max_airspeed() -> None:
    from supervisor.wind import ground_speed_bounds

    tail = Wind(0.0, 8.0)  # flying north: 23-36 m/s over the ground
    p = _side_threat_tick(tail, pref_speed=34.0)
    assert p.speed > LIMITS.max_speed  # type: ignore[operator]
    lo, hi = ground_speed_bounds(p.heading, tail, LIMITS)  # type: ignore[arg-type]
    assert lo - 1e-9 <= p.speed <= hi + 1e-9  # type: ignore[operator]
    # still air: the same wish is clamped to the airspeed range, as before
    assert _side_threat_tick(None, pref_speed=34.0).speed <= LIMITS.max_speed  # type: ignore[operator]
    # and a slow wish in a tailwind is never below what min airspeed makes over the ground
    p = _side_threat_tick(tail, pref_speed=10.0)
    lo, hi = ground_speed_bounds(p.heading, tail, LIMITS)  # type: ignore[arg-type]
    assert p.speed >= lo - 1e-9 and lo > LIMITS.min_speed  # type: ignore[operator]


def test_headwind_escape_flies_ground_speeds_below_min_airspeed() -> None:
    from supervisor.wind import ground_speed_bounds

    head = Wind(0.0, -8.0)  # flying north: 7-20 m/s over the ground
    p = _side_threat_tick(head, pref_speed=9.0)
    assert p.speed < LIMITS.min_speed  # type: ignore[operator]
    lo, hi = ground_speed_bounds(p.heading, head, LIMITS)  # type: ignore[arg-type]
    assert lo - 1e-9 <= p.speed <= hi + 1e-9  # type: ignore[operator]
    p = _side_threat_tick(head, pref_speed=30.0)
    lo, hi = ground_speed_bounds(p.heading, head, LIMITS)  # type: ignore[arg-type]
    assert p.speed <= hi + 1e-9 and hi < LIMITS.max_speed  # type: ignore[operator]


@settings(max_examples=60, deadline=None)
@given(
    we=st.floats(-12, 12),
    wn=st.floats(-12, 12),
    own_course=st.floats(0, 2 * math.pi),
    peers=st.lists(
        st.tuples(st.floats(-40, 40), st.floats(-40, 40), st.floats(0, 2 * math.pi)),
        min_size=1,
        max_size=4,
    ),
    pref_speed=st.floats(0, 45),
)
def test_escapes_stay_within_the_ground_speed_bounds(
    we: float, wn: float, own_course: float, peers: list, pref_speed: float
) -> None:
    from supervisor.wind import air_targets, ground_speed_bounds

    wind = Wind(we, wn)
    lo, hi = ground_speed_bounds(own_course, wind, LIMITS)
    own = st_(0, 0, v=0.5 * (lo + hi), c=own_course)
    table = {10 + i: st_(x, y, v=20.0, c=c) for i, (x, y, c) in enumerate(peers)}
    ca = CollisionAvoidance(3, LIMITS, PARAMS)
    out = ca.update(own, table, 0.0, straight(own_course, speed=pref_speed), wind=wind)
    if out.proposal is None:
        return
    p = out.proposal
    assert p.heading is not None and p.speed is not None
    lo, hi = ground_speed_bounds(p.heading, wind, LIMITS)
    assert lo - 1e-9 <= p.speed <= hi + 1e-9
    if p.speed > 0.0:  # the wind triangle can fly it within the airspeed range
        _, va = air_targets(p.heading, p.speed, wind, LIMITS)
        assert va is not None and LIMITS.min_speed <= va <= LIMITS.max_speed


#: Outputs of the module before it took a wind (commit 42da8b9), for the scenarios below.
_BEFORE_WIND = [
    (2.6673327318360354, 23.916622448427315, 100.0, "pass-right"),
    (2.792526803190927, 27.80276914365384, 82.91204311617928, "pass-right+descend"),
    (2.523605290112771, 28.0, 118.36636285673973, "pass-right+climb"),
    (3.018411462962043, 17.796307855450486, 100.0, "pass-right"),
    (5.926721568860389, 28.0, 100.0, "pass-right"),
    (1.0471975511965976, 19.14881285642887, 100.0, "pass-right"),
    (5.145426993548502, 28.0, 115.03130394390045, "pass-right+climb"),
    (3.3161255787892263, 21.5, 100.0, "pass-right"),
    (3.6793282873000073, 23.229738707327748, 100.0, "pass-left"),
    (0.9262990518100644, 16.348507041397383, 84.27152169308036, "pass-right+descend"),
    (1.7946234312214788, 15.0, 116.40248404195967, "pass-right+climb"),
    (2.0943951023931953, 15.0, 119.73091239420434, "pass-right+climb"),
]


def test_without_wind_the_escapes_are_what_they_were_before() -> None:
    import random

    rng = random.Random(7)
    got: list[tuple[float | None, float | None, float | None, str]] = []
    while len(got) < len(_BEFORE_WIND):
        own = LocalState(0, 0, 100, rng.uniform(15, 28), rng.uniform(0, 2 * math.pi), 0, 0.0)
        peers = {
            10 + i: LocalState(
                rng.uniform(-60, 60),
                rng.uniform(-60, 60),
                100 + rng.uniform(-8, 8),
                rng.uniform(15, 28),
                rng.uniform(0, 2 * math.pi),
                0,
                -rng.uniform(0, 2),
            )
            for i in range(rng.randint(1, 4))
        }
        pref = Proposal(
            Module.FORMATION,
            heading=rng.uniform(0, 2 * math.pi),
            altitude=100.0,
            speed=rng.uniform(10, 35),
        )
        out = CollisionAvoidance(3, LIMITS, PARAMS).update(own, peers, 0.0, pref)
        if out.proposal is not None:
            p = out.proposal
            got.append((p.heading, p.speed, p.altitude, out.resolution))
    for (h, v, alt, res), (eh, ev, ealt, eres) in zip(got, _BEFORE_WIND, strict=True):
        assert res == eres
        assert (h, v, alt) == pytest.approx((eh, ev, ealt), abs=1e-9)


@pytest.mark.parametrize("geometry", ["side", "head-on", "crossing"])
def test_still_air_wind_is_no_wind(geometry: str) -> None:
    """A zero wind estimate takes the air-mass path and must choose what no wind does."""
    own = st_(0, 0, v=21.0, c=NORTH)
    peer = {
        "side": st_(-15, 0, c=NORTH),
        "head-on": st_(2, 60, c=SOUTH),
        "crossing": st_(-50, 50, c=EAST),
    }[geometry]
    outs = []
    for wind in (None, Wind(0.0, 0.0)):
        ca = CollisionAvoidance(1, LIMITS, PARAMS)
        outs.append(ca.update(own, {2: peer}, 0.0, straight(NORTH, speed=22.0), wind=wind))
    a, b = outs
    assert a.proposal is not None and b.proposal is not None
    assert a.resolution == b.resolution
    assert b.proposal.heading == pytest.approx(a.proposal.heading, abs=1e-9)
    assert b.proposal.speed == pytest.approx(a.proposal.speed, abs=1e-9)
    bad = CollisionAvoidance(1, LIMITS, PARAMS)
    c = bad.update(own, {2: peer}, 0.0, straight(NORTH, speed=22.0), wind=Wind(math.nan, 0.0))
    assert c.proposal == a.proposal and bad.counters["rejected_wind"] == 1


@dataclass
class AirPlane:
    """Point-mass fixed wing in a wind: holds a heading and an airspeed (the wind triangle
    turns the avoidance's ground course and speed into them), drifts with the air mass."""

    x: float
    y: float
    va: float
    psi: float

    def state(self, t: float, w: Wind) -> LocalState:
        ve, vn = self.va * math.sin(self.psi) + w.east, self.va * math.cos(self.psi) + w.north
        return LocalState(self.x, self.y, 100.0, math.hypot(ve, vn), math.atan2(ve, vn), 0.0, t)

    def step(self, p: Proposal, w: Wind, dt: float) -> None:
        from supervisor.wind import air_targets

        assert p.heading is not None
        h, va = air_targets(p.heading, p.speed, w, LIMITS, self.va)
        turn = LIMITS.max_turn_rate(self.va) * dt
        self.psi = wrap_2pi(self.psi + max(-turn, min(turn, wrap_pi(h - self.psi))))
        if va is not None:
            self.va += max(-dt, min(dt, va - self.va))
        self.x += (self.va * math.sin(self.psi) + w.east) * dt
        self.y += (self.va * math.cos(self.psi) + w.north) * dt


@pytest.mark.parametrize(
    ("geometry", "wind"),
    [("head-on", Wind(0.0, 10.0)), ("head-on", Wind(10.0, 0.0)), ("crossing", Wind(7.0, 7.0))],
)
def test_closed_loop_in_wind_keeps_personal_space(geometry: str, wind: Wind) -> None:
    from supervisor.wind import ground_speed_bounds

    if geometry == "head-on":
        planes = {1: AirPlane(0, -400, 20, NORTH), 2: AirPlane(0, 400, 20, SOUTH)}
        wish = {1: NORTH, 2: SOUTH}
    else:
        planes = {1: AirPlane(-300, 0, 20, EAST), 2: AirPlane(0, -300, 20, NORTH)}
        wish = {1: EAST, 2: NORTH}
    cas = {i: CollisionAvoidance(i, LIMITS, PARAMS) for i in planes}
    closest = math.inf
    acted = 0
    for k in range(350):
        t = 0.1 * k
        states = {i: a.state(t, wind) for i, a in planes.items()}
        for i, a in planes.items():
            pref = straight(wish[i], speed=states[i].ground_speed)
            peers = {j: s for j, s in states.items() if j != i}
            out = cas[i].update(states[i], peers, t, pref, wind=wind)
            p = out.proposal or pref
            if out.proposal is not None:
                acted += 1
                lo, hi = ground_speed_bounds(p.heading, wind, LIMITS)  # type: ignore[arg-type]
                assert lo - 1e-9 <= p.speed <= hi + 1e-9  # type: ignore[operator]
            a.step(p, wind, 0.1)
        closest = min(closest, math.dist((planes[1].x, planes[1].y), (planes[2].x, planes[2].y)))
    assert acted > 0
    assert closest > 0.75 * PARAMS.personal_space


# ---------------------------------------------------------------------- silent peers

SUP = AvoidanceParams(personal_space=20.0, emergency_space=10.0, margin_per_second_of_age=1.5)


@pytest.mark.parametrize("age", [5.0, 15.0, 40.0])
def test_a_silent_peer_stays_a_hazard_while_it_could_be_near(age: float) -> None:
    """A peer that stops reporting is dead-reckoned straight on: still a hazard at 15 s and
    40 s of silence (beyond peer_coast_s it is a silent track), with the margin it had."""
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    own = st_(0, 15 + 20 * age, c=NORTH, t=age)
    last = st_(0, 0, c=NORTH, t=0.0)  # flew on with us: 15 m behind when dead-reckoned
    (th,) = ca.assess(own, {2: last}, age)
    assert th.zone is Zone.EMERGENCY
    assert th.distance == pytest.approx(15.0)
    assert th.silent is (age > PARAMS.peer_coast_s)
    assert ca.counters["silent_tracked"] == (1 if age > PARAMS.peer_coast_s else 0)
    out = ca.update(own, {2: last}, age)
    assert out.proposal is not None and out.threats[0].silent is th.silent


def test_a_silent_track_keeps_the_margin_it_had_and_holds_its_altitude() -> None:
    ca = CollisionAvoidance(1, LIMITS, SUP)
    last = st_(0, 0, 100.0, c=NORTH, vs=1.0, w=0.2, t=0.0)
    for age in (20.0, 60.0):
        own = st_(0, 20 * age + 36.0, 110.0, c=NORTH, t=age)
        (th,) = ca.assess(own, {2: last}, age)
        assert th.silent
        # straight on at 20 m/s (no turn), climb extrapolated for peer_coast_s only
        assert th.horizontal_distance == pytest.approx(36.0)
        assert th.vertical_distance == pytest.approx(0.0)
        # margin capped at 1.5 m/s x 10 s = 15 m: 36 m is outside personal space + 15
        assert th.zone is Zone.SYNCHRONIZATION
    assert SUP.age_margin_max == pytest.approx(15.0)
    capped = AvoidanceParams(personal_space=20, emergency_space=10, max_age_margin=4.0)
    assert capped.age_margin_max == 4.0


def test_a_silent_peer_is_dropped_once_outside_everything_it_can_reach() -> None:
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    last = st_(0, 0, c=SOUTH, t=0.0)
    # 11 s of silence, 20 s with the horizon: at most 560 m + personal space from its last fix
    near = st_(0, 550, c=NORTH, t=11.0)
    (th,) = ca.assess(near, {2: last}, 11.0)
    assert th.silent and th.zone is Zone.FAR  # far, but it could be here: kept
    towards = st_(0, 700, c=SOUTH, t=11.0)
    assert len(ca.assess(towards, {2: last}, 11.0)) == 1  # outside but closing: kept
    away = st_(0, 700, c=NORTH, t=11.0)
    assert ca.assess(away, {2: last}, 11.0) == []
    assert ca.counters["silent_dropped_clear"] == 1
    assert ca.assess(near, {2: last}, 12.0) == []  # stays dropped
    # it reports again: a peer like any other; silent again later: a new silent track
    fresh = st_(0, 0, c=SOUTH, t=12.0)
    assert len(ca.assess(near, {2: fresh}, 12.0)) == 1
    (th,) = ca.assess(replace(near, t=23.0), {2: fresh}, 23.0)
    assert th.silent and ca.counters["silent_tracked"] == 2
    # in a wind the reachable set drifts with the air mass
    ca2 = CollisionAvoidance(1, LIMITS, PARAMS)
    downwind = st_(0, 700, c=NORTH, t=11.0)
    assert len(ca2.assess(downwind, {2: last}, 11.0, wind=Wind(0.0, 10.0))) == 1
    assert ca2.assess(downwind, {2: last}, 11.0, wind=Wind(0.0, -10.0)) == []


def test_a_silent_ghost_that_stays_far_is_dropped_and_one_alongside_is_kept() -> None:
    """A peer out of radio range, or an old leader whose formation turned away, stops
    counting after silent_clear_s beyond watch space; a dead follower flying on in its slot
    stays watched (it may really be there) but pushes nobody out of a 40 m slot."""
    ca = CollisionAvoidance(1, LIMITS, SUP)
    ghost = st_(-300, 0, c=NORTH, t=0.0)  # 300 m to the west, flying parallel
    neighbour = st_(40, 0, c=NORTH, t=0.0)  # a dead follower 40 m abeam
    for k in range(0, 301):
        now = 11.0 + 0.1 * k
        own = st_(0, 20 * now, c=NORTH, t=now)
        out = ca.update(own, {2: ghost, 3: neighbour}, now, straight(NORTH))
        assert out.proposal is None  # neither pushes the formation about
        ids = {th.peer_id for th in out.threats}
        assert 3 in ids
        if now < 11.0 + SUP.silent_clear_s - 0.05:
            assert 2 in ids
    assert 2 not in ids and ca.counters["silent_dropped_far"] == 1
    (th,) = out.threats
    assert th.silent and th.zone is Zone.SYNCHRONIZATION


def test_a_silent_follower_no_longer_gives_way_to_its_leader() -> None:
    own = st_(0, 0, c=NORTH, t=12.0)
    ca = CollisionAvoidance(1, LIMITS, SUP)
    ca.give_way = frozenset({2})
    # 30 m ahead, 9 s old (margin 13.5 m): personal space, but a live follower keeps out
    # of our way
    late = st_(0, 30 - 20 * 9.0, c=NORTH, t=3.0)
    (th,) = ca.assess(own, {2: late}, 12.0)
    assert not th.silent and th.zone is Zone.SYNCHRONIZATION
    dead = st_(0, 30 - 20 * 12.0, c=NORTH, t=0.0)  # 12 s: dead-reckoned to the same place
    (th,) = ca.assess(own, {2: dead}, 12.0)
    assert th.silent and th.zone is Zone.PERSONAL


def test_a_follower_fallen_silent_gives_way_no_more_long_before_it_is_a_silent_track() -> None:
    """Peer 2 has not reported for 4 s while peer 3 is heard: its supervisor is dead and its
    autopilot flies on its own, so it is not keeping out of the leader's way (the bench's
    leader that counted on it came to 6 m of it). When both are 4 s old it is the link, and
    a live follower still gives way."""
    now = 12.0
    own = st_(0, 0, c=NORTH, t=now)
    ca = CollisionAvoidance(1, LIMITS, SUP)
    ca.give_way = frozenset({2, 3})
    late = st_(0, 45 - 20 * 4.0, c=NORTH, t=now - 4.0)  # 45 m ahead, flying with us
    far = st_(300, 0, c=NORTH, t=now - 0.2)
    th = {t.peer_id: t for t in ca.assess(own, {2: late, 3: far}, now)}
    assert not th[2].silent and th[2].zone is Zone.PERSONAL
    assert ca.counters["fallen_silent_ticks"] == 1
    blackout = st_(300, -80, c=NORTH, t=now - 4.0)
    th = {t.peer_id: t for t in ca.assess(own, {2: late, 3: blackout}, now)}
    assert th[2].zone is Zone.SYNCHRONIZATION
    assert ca.counters["fallen_silent_ticks"] == 1


def test_a_follower_on_a_collision_course_is_not_counted_on_to_give_way() -> None:
    """A live follower keeping its slot 15 m off is only watched by its leader; one
    overtaking it from behind on a collision course (a miss inside emergency space within
    the horizon) is a threat: a follower giving way would not be on it, and one whose
    supervisor just died is not known to be dead for seconds more."""
    own = st_(0, 0, c=NORTH)
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    ca.give_way = frozenset({2})
    (th,) = ca.assess(own, {2: st_(15, 0, c=NORTH)}, 0.0)
    assert th.zone is Zone.SYNCHRONIZATION
    overtaking = st_(2, -40, v=28.0, c=NORTH)  # 8 m/s faster, 2 m abeam: 5 s to go
    (th,) = ca.assess(own, {2: overtaking}, 0.0)  # a lone peer: nothing to compare it with
    assert th.tcpa == pytest.approx(5.0) and th.zone is Zone.PERSONAL
    assert ca.update(own, {2: overtaking}, 0.0).proposal is not None


def test_a_follower_on_a_collision_course_heard_like_the_others_gives_way() -> None:
    """With another peer to compare with, a follower on a collision course is counted on to
    give way while it is heard as recently as the others (on a 3 s link the leader dodging
    every predicted miss of its followers threw the formation into disorder), and is a
    threat once its report lags the freshest other's by more than ``LAGGING_S``."""
    now = 10.0
    own = st_(0, 0, c=NORTH, t=now)
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    ca.give_way = frozenset({2, 3})
    neighbour = st_(-40, -20, c=NORTH, t=now - 3.0)  # a 3 s link, both heard alike

    def overtaking(age: float) -> LocalState:  # 8 m/s faster, 2 m abeam: 5 s to go now
        return st_(2, -40 - 28.0 * age, v=28.0, c=NORTH, t=now - age)

    th = {t.peer_id: t for t in ca.assess(own, {2: overtaking(3.0), 3: neighbour}, now)}
    assert th[2].tcpa == pytest.approx(5.0, abs=0.01) and th[2].zone is Zone.SYNCHRONIZATION
    lag = LAGGING_S + 0.5
    th = {t.peer_id: t for t in ca.assess(own, {2: overtaking(3.0 + lag), 3: neighbour}, now)}
    assert th[2].zone is Zone.PERSONAL


def test_lagging_compares_with_the_freshest_other_peer() -> None:
    assert lagging({}) == frozenset()
    assert lagging({2: 9.0}) == frozenset({2})  # a pair cannot tell
    assert lagging({2: 3.1, 3: 3.3, 4: 3.0}) == frozenset()
    assert lagging({2: 4.5, 3: 3.3, 4: 3.0}) == frozenset({2})
    assert lagging({2: 0.2, 3: 1.4}) == frozenset({3})


def test_a_silent_peer_keeps_the_better_models_projection() -> None:
    """Past ``peer_coast_s`` a peer is a silent track, but the better model's projection
    (the formation's leader estimate) still places it: a straight line from its last report
    put a turning leader 40 m off, onto a follower, in a blackout."""
    now = 12.0
    own = st_(0, 0, c=NORTH, t=now)
    ca = CollisionAvoidance(1, LIMITS, SUP)
    last = st_(0, -240, c=NORTH, t=0.0)  # straight on: 0 m from us now
    better = st_(-60, 10, c=WEST, t=now)  # where the leader estimate has it
    (th,) = ca.assess(own, {2: last}, now, estimates={2: better})
    assert th.silent and th.distance == pytest.approx(math.hypot(60.0, 10.0))
    (th,) = ca.assess(own, {2: last}, now)
    assert th.distance == pytest.approx(0.0, abs=1e-6)


def test_a_dead_follower_flying_on_is_avoided_when_the_formation_turns() -> None:
    """Closed loop: the bench's dead follower. Peer 2 stops reporting at 5 s and its
    autopilot flies straight on; at 20 s the own aircraft's formation wish turns across its
    track. Without avoidance it would fly through it."""

    def run(avoid: bool) -> float:
        a = Aircraft(1, 40.0, 20.0, 100, 20, NORTH)  # its slot: 40 m abeam, 20 m ahead
        b = Aircraft(2, 0.0, 0.0, 100, 20, NORTH)
        ca = CollisionAvoidance(1, LIMITS, SUP)
        last = b.state(0.0)
        closest = math.inf
        for k in range(500):
            t = 0.1 * k
            if t <= 5.0:
                last = b.state(t)
            wish = straight(NORTH if t < 20.0 else WEST)
            chosen = wish
            if avoid:
                out = ca.update(a.state(t), {2: last}, t, wish)
                if out.proposal is not None:
                    p = out.proposal
                    chosen = Proposal(p.source, p.heading, p.altitude or 100.0, p.speed)
            a.step(chosen, 0.1)
            b.step(straight(NORTH), 0.1)
            closest = min(closest, math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)))
        return closest

    assert run(avoid=False) < SUP.emergency_space
    assert run(avoid=True) > SUP.personal_space


def test_peer_coast_s_must_be_positive() -> None:
    with pytest.raises(ConfigError, match="peer_coast_s"):
        AvoidanceParams(personal_space=20.0, emergency_space=10.0, peer_coast_s=0.0)
    with pytest.raises(ConfigError, match="max_age_margin"):
        AvoidanceParams(personal_space=20.0, emergency_space=10.0, max_age_margin=-1.0)


def test_a_better_estimate_replaces_the_projection_but_not_the_age() -> None:
    own = st_(0, 0, c=NORTH, t=10.0)
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    report = st_(0, -100, c=NORTH, t=7.0)  # straight-line: 40 m behind at now = 10
    (th,) = ca.assess(own, {2: report}, 10.0)
    assert th.distance == pytest.approx(40.0)
    better = st_(0, 15, c=NORTH, t=10.0)  # the formation controller knows better
    (th,) = ca.assess(own, {2: report}, 10.0, estimates={2: better})
    assert th.distance == pytest.approx(15.0) and th.age == pytest.approx(3.0)
    # 15 m is personal space on fresh data; 3 s old data grows the spheres by 15 m
    assert th.zone is Zone.EMERGENCY
    bad = st_(0, math.nan, c=NORTH, t=10.0)
    (th,) = ca.assess(own, {2: report}, 10.0, estimates={2: bad})
    assert th.distance == pytest.approx(40.0)  # a broken estimate is not used


def test_a_rejoin_wish_across_a_neighbour_keeps_it_a_threat() -> None:
    """Flying north beside a neighbour 24 m to its right (clear as it flies), a follower
    whose formation wish is 60 deg right, across the neighbour, gets an escape when it is
    rejoining (its slot far off): released, it would fly that wish into personal space. In
    slot keeping (not rejoining), or with a wish along its course, it is left alone."""
    own = st_(0.0, 0.0, c=NORTH)
    peer = {2: st_(24.0, 0.0, c=NORTH)}
    wish = straight(math.radians(60.0))
    ca = CollisionAvoidance(1, LIMITS, PARAMS)
    out = ca.update(own, peer, 0.0, preferred=wish, rejoining=True)
    assert out.proposal is not None and out.worst_zone is Zone.PERSONAL
    assert out.threats[0].peer_id == 2 and out.threats[0].zone is Zone.PERSONAL
    assert ca.counters["wish_conflict_ticks"] == 1
    for kwargs in ({"preferred": wish}, {"preferred": straight(NORTH), "rejoining": True}):
        other = CollisionAvoidance(1, LIMITS, PARAMS)
        clear = other.update(own, peer, 0.0, **kwargs)  # type: ignore[arg-type]
        assert clear.proposal is None and clear.worst_zone not in (Zone.PERSONAL,
                                                                    Zone.EMERGENCY)
        assert other.counters["wish_conflict_ticks"] == 0
    # a wish turning away from the neighbour is no conflict either
    away = CollisionAvoidance(1, LIMITS, PARAMS).update(
        own, peer, 0.0, preferred=straight(math.radians(-60.0)), rejoining=True)
    assert away.proposal is None
