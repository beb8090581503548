"""The formation's turn-rate limit, the leader's paced own plan, and "change formation"."""

from __future__ import annotations

import math

import pytest

from hil.nodes import OwnPlan
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.templates import make_formation, reshaped
from supervisor.formation.turns import formation_turn_rate, slot_speed_in_turn
from supervisor.model import AircraftLimits, G

LIM = AircraftLimits()


def slot(along: float, cross: float) -> SlotGeometry:
    return SlotGeometry(along, cross, 0.0, 0.0, 1e9)


def test_slot_speed_rigid_body() -> None:
    # inside of a right turn is slower, outside faster, a slot behind swings out
    assert slot_speed_in_turn(20.0, 0.1, 0.0, 40.0) == pytest.approx(16.0)
    assert slot_speed_in_turn(20.0, 0.1, 0.0, -40.0) == pytest.approx(24.0)
    assert slot_speed_in_turn(20.0, 0.1, -40.0, 0.0) == pytest.approx(math.hypot(20, 4))


def test_lone_leader_turns_at_its_bank_fraction() -> None:
    w = formation_turn_rate([], LIM, 20.0, bank_fraction=0.6)
    assert w == pytest.approx(G * math.tan(0.6 * LIM.max_bank) / 20.0, rel=1e-2)


def test_every_slot_stays_flyable_at_the_limit() -> None:
    slots = [slot(-28.3, 28.3), slot(-28.3, -28.3), slot(-56.6, 56.6)]
    w = formation_turn_rate(slots, LIM, 20.0)
    assert 0.0 < w < LIM.max_turn_rate(20.0)
    for s in slots:
        for sign in (1, -1):
            v = slot_speed_in_turn(20.0, sign * w, s.along, s.cross)
            assert LIM.min_speed + 3.0 <= v <= LIM.max_speed - 3.0
    # a little faster and some slot is out of its speed range
    w2 = w * 1.05
    assert any(not LIM.min_speed + 3.0 <= slot_speed_in_turn(20.0, sg * w2, s.along, s.cross)
               <= LIM.max_speed - 3.0 for s in slots for sg in (1, -1))


def test_wider_formations_turn_slower() -> None:
    rates = [formation_turn_rate([slot(-k * 28.3, k * 28.3), slot(-k * 28.3, -k * 28.3)],
                                 LIM, 20.0) for k in (1, 2, 4)]
    assert rates[0] > rates[1] > rates[2] > 0.0


def test_tail_swing_limits_a_long_line_astern() -> None:
    w = formation_turn_rate([slot(-80.0, 0.0)], LIM, 20.0, max_swing=math.radians(20))
    assert math.atan2(w * 80.0, 20.0) <= math.radians(20.0) + 1e-9
    assert formation_turn_rate([slot(-80.0, 0.0)], LIM, 20.0, max_swing=math.radians(60)) > w


def test_turn_rate_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="speed"):
        formation_turn_rate([], LIM, math.nan)
    with pytest.raises(ValueError, match="bank_fraction"):
        formation_turn_rate([], LIM, 20.0, bank_fraction=1.5)


def test_own_plan_paces_its_turns() -> None:
    legs = [(0.0, math.radians(45), 0.0, 20.0), (10.0, math.radians(135), 0.5, 20.0)]
    paced = OwnPlan(legs, 300.0, turn_rate=math.radians(5.0))
    assert math.degrees(paced.targets(5.0)[0]) == pytest.approx(45.0)
    assert math.degrees(paced.targets(12.0)[0]) == pytest.approx(55.0)
    assert math.degrees(paced.targets(28.0)[0]) == pytest.approx(135.0)  # 90 deg in 18 s
    assert math.degrees(paced.targets(100.0)[0]) == pytest.approx(135.0)
    assert paced.targets(12.0)[1] == pytest.approx(301.0)
    # the short way round, across north
    left = OwnPlan([(0.0, math.radians(10), 0.0, 20.0), (1.0, math.radians(330), 0.0, 20.0)],
                   0.0, turn_rate=math.radians(10.0))
    assert math.degrees(left.targets(2.0)[0]) == pytest.approx(0.0, abs=1e-9)
    assert math.degrees(left.targets(3.0)[0]) == pytest.approx(350.0)
    unpaced = OwnPlan(legs, 300.0)
    assert math.degrees(unpaced.targets(10.5)[0]) == pytest.approx(135.0)
    with pytest.raises(ValueError, match="turn_rate"):
        OwnPlan(legs, 300.0, turn_rate=-1.0)


def test_reshaped_keeps_aircraft_leader_and_spacing() -> None:
    v = make_formation("v", 4, 40.0, personal_space=20.0, emergency_space=10.0)
    la = reshaped(v, "line_astern")
    assert [(d.name, d.aircraft_id) for d in la.drones] == \
        [(d.name, d.aircraft_id) for d in v.drones]
    assert la.leader_name == v.leader_name
    g = la.slot_geometry("2")
    assert (g.along, g.cross) == pytest.approx((-40.0, 0.0))
    assert la.slot_geometry("4").along == pytest.approx(-120.0)
    # around another leader: that aircraft leads the new shape
    re = reshaped(v.with_leader("3", keep_old_leader=True), "echelon_right")
    assert re.leader_name == "3"
    assert {d.name for d in re.followers()} == {"1", "2", "4"}
