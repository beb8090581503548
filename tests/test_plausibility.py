"""supervisor.plausibility: what two successive states of one airframe may differ by."""

from __future__ import annotations

import math

import pytest

from supervisor.model import AircraftLimits, LocalState
from supervisor.plausibility import KINDS, MAX_WIND, Envelope, implausible

ENV = Envelope.for_limits(AircraftLimits())
PREV = LocalState(0.0, 0.0, 300.0, 20.0, 0.0, 0.0, 10.0)


def after(dt: float, **kw: float) -> LocalState:
    """PREV flown straight north for ``dt`` s, with fields overridden by ``kw``."""
    base = {"x": 0.0, "y": 20.0 * dt, "z": 300.0, "ground_speed": 20.0, "course": 0.0,
            "vertical_speed": 0.0, "t": PREV.t + dt}
    base.update(kw)
    return LocalState(**base)


def test_the_envelope_follows_the_airframe() -> None:
    lim = AircraftLimits()
    assert ENV.max_ground_speed == lim.max_speed + MAX_WIND
    assert ENV.max_climb == 3.0 * lim.max_climb_rate
    assert ENV.max_course_rate == pytest.approx(3.0 * lim.max_turn_rate(lim.min_speed))


@pytest.mark.parametrize("dt", [0.05, 0.1, 0.5, 2.0, 10.0])
def test_what_an_aircraft_can_do_is_plausible(dt: float) -> None:
    assert implausible(PREV, after(dt), ENV) is None
    # a hard turn at the bank limit, climbing at the airframe's rate, slowing down
    rate = AircraftLimits().max_turn_rate(20.0)
    turned = min(rate * dt, math.pi / 2)
    assert implausible(PREV, after(dt, course=turned, z=300.0 + 3.0 * dt,
                                   ground_speed=max(20.0 - 2.0 * dt, 15.0)), ENV) is None


@pytest.mark.parametrize(("kind", "kw"), [
    ("implausible_speed", {"ground_speed": 54.0}),
    ("position_jump", {"x": 60.0}),
    ("implausible_climb", {"z": 312.0}),
    ("implausible_climb", {"z": 288.0}),
    ("implausible_acceleration", {"ground_speed": 24.5}),
    ("implausible_turn", {"course": math.radians(40.0)}),
    ("out_of_order", {"t": PREV.t}),
])
def test_each_impossible_change_is_named(kind: str, kw: dict[str, float]) -> None:
    assert kind in KINDS
    assert implausible(PREV, after(0.1, **kw), ENV) == kind


def test_without_a_previous_state_only_the_envelope_counts() -> None:
    assert implausible(None, after(0.1, x=1e6, z=9000.0), ENV) is None
    assert implausible(None, after(0.1, ground_speed=60.0), ENV) == "implausible_speed"


def test_course_says_nothing_at_a_standstill() -> None:
    slow = LocalState(0.0, 0.0, 300.0, 2.0, 0.0, 0.0, 10.0)
    assert implausible(slow, LocalState(0.0, 0.2, 300.0, 2.0, math.pi, 0.0, 10.1), ENV) is None


def test_the_jump_bound_grows_with_the_age_of_the_last_state() -> None:
    far = after(30.0, y=20.0 * 30.0 + 100.0)  # 100 m off after 30 s: (20 + 5) * 30 allows it
    assert implausible(PREV, far, ENV) is None
    assert implausible(PREV, after(1.0, y=20.0 + 30.0), ENV) == "position_jump"
