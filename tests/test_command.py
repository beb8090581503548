"""Blending module proposals into one command, and clamping it into SUP_Command values."""

from __future__ import annotations

import math

import pytest

from supervisor.command import blend, command_values, from_proposal
from supervisor.model import Command, Module, Proposal


def _deg(rad: float | None) -> float:
    assert rad is not None
    return math.degrees(rad) % 360.0


def test_blend_of_350_and_10_degrees_is_north_not_south() -> None:
    props = {Module.FORMATION: Proposal(Module.FORMATION, heading=math.radians(350)),
             Module.COLLISION_AVOIDANCE: Proposal(Module.COLLISION_AVOIDANCE,
                                                  heading=math.radians(10))}
    cmd = blend(props, {Module.FORMATION: 1.0, Module.COLLISION_AVOIDANCE: 1.0})
    assert cmd.in_control
    h = _deg(cmd.heading)
    assert min(h, 360.0 - h) == pytest.approx(0.0, abs=1e-6)


def test_blend_weights_pull_towards_the_heavier_module() -> None:
    props = {Module.FORMATION: Proposal(Module.FORMATION, heading=0.0, altitude=100.0,
                                        speed=20.0),
             Module.NAVIGATION: Proposal(Module.NAVIGATION, heading=math.radians(90),
                                         altitude=200.0, speed=30.0)}
    cmd = blend(props, {Module.FORMATION: 3.0, Module.NAVIGATION: 1.0})
    # circular mean of 0 (w 3) and 90 (w 1): atan2(1, 3)
    assert _deg(cmd.heading) == pytest.approx(math.degrees(math.atan2(1, 3)), abs=1e-6)
    assert cmd.altitude == pytest.approx(125.0)
    assert cmd.speed == pytest.approx(22.5)


def test_blend_zero_weight_and_missing_targets_do_not_take_part() -> None:
    props = {Module.FORMATION: Proposal(Module.FORMATION, heading=math.radians(45)),
             Module.NAVIGATION: Proposal(Module.NAVIGATION, heading=math.radians(200),
                                         altitude=300.0)}
    cmd = blend(props, {Module.FORMATION: 1.0, Module.NAVIGATION: 0.0})
    assert _deg(cmd.heading) == pytest.approx(45.0)
    assert cmd.altitude is None and cmd.speed is None


def test_blend_with_no_opinions_releases_the_autopilot() -> None:
    props = {Module.FORMATION: Proposal(Module.FORMATION)}
    cmd = blend(props, {Module.FORMATION: 1.0, Module.NAVIGATION: 1.0})
    assert cmd == Command(None, None, None, in_control=False)
    assert blend({}, {}) == Command.release()
    assert from_proposal(None) == Command.release()
    assert from_proposal(Proposal(Module.NAVIGATION)) == Command.release()


def test_blend_of_opposite_headings_has_no_heading() -> None:
    props = {Module.FORMATION: Proposal(Module.FORMATION, heading=0.0),
             Module.NAVIGATION: Proposal(Module.NAVIGATION, heading=math.pi)}
    cmd = blend(props, {Module.FORMATION: 1.0, Module.NAVIGATION: 1.0})
    assert cmd.heading is None
    assert cmd.in_control  # there were opinions; they cancelled


def test_command_values_are_degrees_and_wrapped() -> None:
    v = command_values(Command(math.radians(-10.0), 300.0, 22.0, in_control=True))
    assert v["TargetHeading"] == pytest.approx(350.0)
    assert v["InControl"] == 1 and v["HoldHeading"] == 1 and v["HoldAltitude"] == 1
    assert v["HoldSpeed"] == 1
    assert v["TargetAltitude"] == 300.0 and v["TargetSpeed"] == 22.0
    v = command_values(Command(math.radians(725.0), None, None, in_control=True))
    assert v["TargetHeading"] == pytest.approx(5.0)
    assert v["HoldAltitude"] == 0 and v["HoldSpeed"] == 0
    # just below 360 must not round up to 360.00 (out of the signal range)
    v = command_values(Command(2 * math.pi - 1e-7, None, None, in_control=True))
    assert 0.0 <= v["TargetHeading"] <= 359.99


def test_command_values_clamp_into_contract_ranges() -> None:
    v = command_values(Command(0.0, 50_000.0, 500.0, in_control=True))
    assert v["TargetAltitude"] == 12607.0 and v["TargetSpeed"] == 100.0
    v = command_values(Command(0.0, -9_000.0, -3.0, in_control=True))
    assert v["TargetAltitude"] == -500.0 and v["TargetSpeed"] == 0.0


def test_released_command_holds_nothing() -> None:
    v = command_values(Command.release())
    assert v["InControl"] == 0
    assert v["HoldHeading"] == v["HoldAltitude"] == v["HoldSpeed"] == 0


def test_command_values_encode_strictly() -> None:
    from supervisor.io.contract import Contract

    c = Contract.load()
    for cmd in (Command(math.radians(359.999), 12607.0, 100.0, True), Command.release(),
                Command(math.radians(-0.001), -500.0, 0.0, True)):
        fid, data = c.encode("SUP_Command", command_values(cmd))
        assert fid == c.frame_id("SUP_Command") and len(data) == 8
