"""Join layers: a follower away from its slot flies above or below the formation's slots."""

from __future__ import annotations

import math
import uuid
from dataclasses import replace
from pathlib import Path

import pytest

from supervisor.app import Supervisor
from supervisor.config import parse_config
from supervisor.formation import PredictiveController, make_controller
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.joinlayer import MIN_MERGE_M, join_layers, layer_altitude, layer_band
from supervisor.formation.templates import make_formation
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits, LocalState, Mode
from supervisor.navigation.mission import parse_mission

LIM = AircraftLimits()
D = math.hypot(30.0, 30.0)
SLOT = SlotGeometry(-30.0, 30.0, 0.0, D - 8.0, D + 8.0, 4.0, D, join_layer=20.0,
                    join_merge=12.0)
LEAD = LocalState(0.0, 0.0, 300.0, 20.0, 0.0, 0.0, 0.0)


def test_flat_v_alternates_above_and_below_a_personal_space_apart() -> None:
    pos = {"L": (0.0, 0.0, 0.0), "a": (-30.0, 30.0, 0.0), "b": (-30.0, -30.0, 0.0)}
    out = join_layers(pos, ["a", "b"], {"a": 20.0, "b": 20.0})
    assert out["a"] == pytest.approx((20.0, 0.5 * (D - 20.0)))
    assert out["b"] == pytest.approx((-20.0, 0.5 * (D - 20.0)))


def test_stacked_slots_layers_clear_the_highest_and_lowest_slot() -> None:
    pos = {"L": (0.0, 0.0, 0.0), "a": (-40.0, 0.0, 15.0), "b": (-80.0, 0.0, -10.0),
           "c": (-120.0, 0.0, 5.0)}
    out = join_layers(pos, ["a", "b", "c"], {"a": 10.0, "b": 10.0, "c": 10.0})
    # above the highest slot (15 m) or below the lowest (-10 m), from each own slot
    assert out["a"][0] == pytest.approx(25.0 - 15.0)
    assert out["b"][0] == pytest.approx(-20.0 + 10.0)
    assert out["c"][0] == pytest.approx(25.0 - 5.0)
    # nearest other position 40 m: merge at half of 40 - 10 m
    assert out["a"][1] == pytest.approx(15.0)


def test_close_slots_still_merge_and_no_radius_no_layer() -> None:
    pos = {"L": (0.0, 0.0, 0.0), "a": (-10.0, 10.0, 0.0)}
    layer, merge = join_layers(pos, ["a"], {"a": 20.0})["a"]
    assert layer == 20.0 and merge == MIN_MERGE_M
    assert join_layers(pos, ["a"], {"a": 0.0})["a"] == (0.0, 0.0)


@pytest.mark.parametrize("spacing", [25.0, 30.0, 40.0, 60.0])
def test_within_personal_space_of_another_slot_a_joiner_is_on_its_full_layer(
        spacing: float) -> None:
    """Wherever a follower can be horizontally within personal space of another slot, its
    own slot is at least twice the merge distance away; at its slot's height it is at
    least halfway between a radius and the nearest distance from every other slot."""
    r = 20.0
    pos = {"L": (0.0, 0.0, 0.0), "a": (-spacing, spacing, 0.0),
           "b": (-spacing, -spacing, 0.0)}
    merge = join_layers(pos, ["a", "b"], {"a": r, "b": r})["a"][1]
    nearest = math.hypot(spacing, spacing)
    assert 2.0 * merge <= nearest - r + 1e-9
    assert nearest - merge >= r


def test_formation_spec_gives_each_slot_its_layer() -> None:
    spec = make_formation("v", 3, spacing=40.0, personal_space=20.0, emergency_space=10.0)
    names = [d.name for d in spec.followers()]
    layers = [spec.slot_geometry(n).join_layer for n in names]
    assert sorted(layers) == [-20.0, 20.0]
    assert all(spec.slot_geometry(n).join_merge == pytest.approx(10.0) for n in names)


def own_at(dx: float, dy: float, z: float = 300.0) -> LocalState:
    """A follower ``(dx, dy)`` m from SLOT's point (east, north), heading north."""
    return LocalState(30.0 + dx, -30.0 + dy, z, 20.0, 0.0, 0.0, 0.0)


def test_far_from_the_slot_the_follower_flies_its_layer() -> None:
    ctrl = PredictiveController(LIM)
    far = ctrl.update(own_at(0.0, -200.0), LEAD, SLOT, 0.0).proposal
    assert far.mode == Mode.SYNCHRONIZATION
    assert far.altitude == pytest.approx(320.0)
    # between twice the merge distance and the merge distance: part of the way
    ctrl.reset()
    mid = ctrl.update(own_at(0.0, -18.0), LEAD, SLOT, 0.0).proposal
    assert mid.altitude == pytest.approx(300.0 + 20.0 * (18.0 - 12.0) / 12.0)
    ctrl.reset()
    near = ctrl.update(own_at(0.0, -11.0), LEAD, SLOT, 0.0).proposal
    assert near.altitude == pytest.approx(300.0)


def test_in_maintain_mode_no_layer_and_the_switch_turns_it_off() -> None:
    ctrl = PredictiveController(LIM)
    assert ctrl.update(own_at(0.0, 0.0), LEAD, SLOT, 0.0).proposal.mode == Mode.MAINTAIN
    # a slot error still within the hysteresis band but beyond twice the merge distance
    # (a slot with a small merge distance): the layer waits for synchronization mode
    small = replace(SLOT, join_merge=3.0)
    out = ctrl.update(own_at(0.0, -7.0), LEAD, small, 0.0).proposal
    assert out.mode == Mode.MAINTAIN and out.altitude == pytest.approx(300.0)
    off = make_controller("predictive", LIM, join_layers=False)
    assert off.update(own_at(0.0, -200.0), LEAD, SLOT, 0.0).proposal.altitude \
        == pytest.approx(300.0)


def test_the_altitude_band_limits_the_layer_not_the_slot() -> None:
    below = replace(SLOT, join_layer=-20.0)
    ctrl = PredictiveController(LIM)
    ctrl.set_altitude_band(290.0, None)  # a floor 10 m below the slot: 5 m of layer left
    assert ctrl.update(own_at(0.0, -200.0), LEAD, below, 0.0).proposal.altitude \
        == pytest.approx(295.0)
    ctrl.set_altitude_band(310.0, 330.0)  # the slot itself below the floor: the slot stays
    assert ctrl.update(own_at(0.0, -200.0), LEAD, below, 0.0).proposal.altitude \
        == pytest.approx(300.0)
    assert ctrl.update(own_at(0.0, -200.0), LEAD, SLOT, 0.0).proposal.altitude \
        == pytest.approx(320.0)  # ceiling 330 - 5: the full layer fits
    ctrl.set_altitude_band(None, 310.0)
    assert ctrl.update(own_at(0.0, -200.0), LEAD, SLOT, 0.0).proposal.altitude \
        == pytest.approx(305.0)
    ctrl.set_altitude_band(None, None)
    assert ctrl.update(own_at(0.0, -200.0), LEAD, below, 0.0).proposal.altitude \
        == pytest.approx(280.0)


def test_the_supervisor_gives_the_layer_the_fence_and_the_avoidance_floor() -> None:
    home = (45.27, 27.96, 300.0)
    mission = parse_mission({
        "version": 1, "name": "fenced", "home": {"lat": home[0], "lon": home[1],
                                                 "alt": home[2]},
        "geofence": {"polygon": [[45.26, 27.95], [45.29, 27.95], [45.29, 27.97],
                                 [45.26, 27.97]], "floor": 250.0, "ceiling": 500.0},
        "waypoints": [{"lat": 45.28, "lon": 27.96, "alt": 400.0}]}, "<m>")
    raw = {"aircraft": {"name": "a", "id": 1, "home": list(home)},
           "can": {"interface": "virtual", "channel": uuid.uuid4().hex},
           "avoidance": {"params": {"min_altitude": 270.0}}}
    cfg = parse_config(raw, Path("<join layer test>"))
    io = IOManager(Contract.load(), cfg.can, threaded=False)
    sup = Supervisor(cfg, io, mission=mission)
    try:
        assert isinstance(sup.controller, PredictiveController)
        assert sup.controller.altitude_band == (275.0, math.inf)  # before the fence is known
        assert sup._frame_ready() is not None
        # the higher floor of the two (the avoidance's 270 m over the fence's 250 m), the
        # fence's ceiling, each 5 m inside
        assert sup.controller.altitude_band == (275.0, 495.0)
    finally:
        sup.shutdown()
        io.shutdown()


def test_layer_altitude_limits_only_the_move() -> None:
    band = layer_band(250.0, 400.0)
    assert band == (255.0, 395.0)
    assert layer_altitude(300.0, -20.0, band) == 280.0
    assert layer_altitude(265.0, -20.0, band) == 255.0  # down to the floor's margin
    assert layer_altitude(250.0, -20.0, band) == 250.0  # already below it: stays
    assert layer_altitude(385.0, 20.0, band) == 395.0
    assert layer_altitude(398.0, 20.0, band) == 398.0
    assert layer_altitude(300.0, 20.0, layer_band(None, None)) == 320.0
