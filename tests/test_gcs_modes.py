"""Issue 12: SET_MODE, MAV_CMD_DO_SET_MODE and COMMAND_INT from a real pymavlink ground
station, into the same operator-command path as COMMAND_LONG."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import in_formation_flight
from test_gcs import AIRCRAFT, Ground, acks, make_rig

from supervisor.formation.spec import FormationSpec
from supervisor.gcs import keys
from supervisor.gcs.commands import (
    MODE_AGENT_OFF,
    MODE_AGENT_ON,
    MODE_RESUME,
    map_command,
    map_mode,
)
from supervisor.model import Module

CUSTOM = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


@pytest.mark.parametrize(("base", "custom", "expected"), [
    (CUSTOM, MODE_AGENT_OFF, "agent-off"),
    (CUSTOM | mav.MAV_MODE_FLAG_SAFETY_ARMED, MODE_AGENT_ON, "agent-on"),
    (CUSTOM, MODE_RESUME, "resume"),
    (CUSTOM, 2, None),  # a formation mode: the rules choose those, not the ground
    (0, MODE_AGENT_OFF, None),  # not a custom mode
    (CUSTOM, math.nan, None),
    (math.inf, MODE_AGENT_OFF, None),
])
def test_custom_modes_map_to_operator_commands(base: float, custom: float,
                                               expected: str | None) -> None:
    m = map_mode(base, custom)
    assert m.command == expected
    assert m.result == (mav.MAV_RESULT_ACCEPTED if expected else mav.MAV_RESULT_DENIED)
    assert map_command(mav.MAV_CMD_DO_SET_MODE, base, custom) == m


def test_set_mode_and_command_int_take_effect_signed_and_are_refused_unsigned(
        v3: FormationSpec, tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    g = Ground(keys.generate(key_file))
    stranger = Ground(system=254)
    rig = make_rig(v3, g.port, key_file)
    sysid = AIRCRAFT + 1
    try:
        sup = rig.sup
        assert sup is not None and sup.gcs is not None
        flight = in_formation_flight(rig)
        flight.run(0.6)
        g.drain()

        def answered(send: Any) -> list[tuple[int, int]]:
            send()
            flight.run(0.3)
            return acks(g.drain())

        ok = mav.MAV_RESULT_ACCEPTED
        assert answered(lambda: g.conn.mav.set_mode_send(sysid, CUSTOM, MODE_AGENT_OFF)) == [
            (mav.MAVLINK_MSG_ID_SET_MODE, ok)]
        assert not sup.agent_enabled
        assert answered(lambda: g.conn.mav.command_long_send(
            sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0, CUSTOM, MODE_AGENT_ON, 0, 0, 0, 0, 0)) == [
            (mav.MAV_CMD_DO_SET_MODE, ok)]
        assert sup.agent_enabled
        flight.run(0.5)
        assert sup.last is not None and sup.last.module is Module.FORMATION
        # a mode the rules choose: denied with the reason
        assert answered(lambda: g.conn.mav.set_mode_send(sysid, CUSTOM, 2)) == [
            (mav.MAVLINK_MSG_ID_SET_MODE, mav.MAV_RESULT_DENIED)]
        # unsigned, from a station without the key: denied and counted, nothing changes
        (addr,) = g.conn.clients
        wire = stranger.conn.mav.set_mode_encode(sysid, CUSTOM, MODE_AGENT_OFF).pack(
            stranger.conn.mav)
        stranger.conn.port.sendto(wire, addr)
        flight.run(0.3)
        # (the answer goes where the aircraft's udpout link goes: the first station)
        assert acks(g.drain()) == [(mav.MAVLINK_MSG_ID_SET_MODE, mav.MAV_RESULT_DENIED)]
        assert sup.agent_enabled and sup.gcs.counters["unsigned"] == 1
        # COMMAND_INT: return to launch, as COMMAND_LONG
        assert answered(lambda: g.conn.mav.command_int_send(
            sysid, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0,
            0, 0, 0, 0, 0, 0, 0)) == [(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, ok)]
        assert sup.last.module is Module.FAILSAFE
        assert answered(lambda: g.conn.mav.command_int_send(
            sysid, 1, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_DO_REPOSITION, 0, 0,
            0, 0, 0, 0, 0, 0, 0)) == [(mav.MAV_CMD_DO_REPOSITION, mav.MAV_RESULT_UNSUPPORTED)]
    finally:
        rig.close()
        g.close()
        stranger.close()
