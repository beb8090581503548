"""Issue 12: the supervisor's settings as MAVLink parameters (supervisor.inflight), read and
set by a real pymavlink ground station over loopback UDP, checked as the config file is."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import in_formation_flight
from test_gcs import AIRCRAFT, Ground, make_rig, statustexts

from supervisor import inflight
from supervisor.config import parse_config
from supervisor.formation.spec import FormationSpec
from supervisor.gcs import keys
from supervisor.model import Module


def test_every_setting_fits_a_mavlink_name_and_reads_the_config() -> None:
    cfg = parse_config({"aircraft": {"name": "a", "id": 3, "home": [45.0, 11.0, 100.0]},
                        "timeouts": {"loiter_s": 42.0}, "failsafe": {"loiter_radius_m": 90.0}},
                       Path("x.toml"))
    from supervisor.formation.predictive import PredictiveParams

    names = [s.name for s in inflight.settings_for(cfg)]
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)
    values = {s.name: inflight.value_of(s, cfg, PredictiveParams())
              for s in inflight.settings_for(cfg)}
    assert (values["SUP_AIRCRAFT_ID"], values["TO_LOITER"], values["FS_LOIT_RAD"]) == (
        3.0, 42.0, 90.0)
    assert values["FM_LOOKAHEAD"] == PredictiveParams().lookahead_s
    assert values["LIM_MAX_BANK"] == pytest.approx(math.degrees(cfg.limits.max_bank))


def test_settings_are_set_in_flight_checked_as_the_config_file_and_refusals_answered(
        v3: FormationSpec, tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    g = Ground(keys.generate(key_file))
    rig = make_rig(v3, g.port, key_file)
    sysid = AIRCRAFT + 1
    try:
        sup = rig.sup
        assert sup is not None and sup.gcs is not None
        flight = in_formation_flight(rig)
        flight.run(0.6)
        g.drain()
        g.conn.mav.param_request_list_send(sysid, 1)
        flight.run(0.2)
        values = {m.param_id: m for m in g.drain() if m.get_type() == "PARAM_VALUE"}
        n = len(inflight.settings_for(sup.config)) + 8  # 8: the ground link's own
        assert len(values) == n and {m.param_count for m in values.values()} == {n}
        assert sorted(m.param_index for m in values.values()) == list(range(n))
        assert values["TO_LOITER"].param_value == 60.0

        def set_(name: str, value: float) -> tuple[float, list[str]]:
            g.conn.mav.param_set_send(sysid, 1, name.encode(), value,
                                      mav.MAV_PARAM_TYPE_REAL32)
            flight.run(0.6)  # STATUSTEXT: 2 a second at most
            got = g.drain()
            (answer,) = [m for m in got if m.get_type() == "PARAM_VALUE"]
            assert answer.param_id == name
            return answer.param_value, statustexts(got)

        # accepted: answered with the new value, in force in the config, rules and controller
        assert set_("TO_LOITER", 30.0) == (30.0, [])
        assert sup.config.timeouts.loiter_s == 30.0
        assert sup._rule_config.loiter_s == 30.0
        assert set_("FM_LOOKAHEAD", 4.0)[0] == 4.0
        assert sup.controller.params.lookahead_s == 4.0  # type: ignore[attr-defined]
        assert set_("FS_LOIT_RAD", 120.0)[0] == 120.0
        assert sup._loiter_spec()[0] == 120.0
        # refused: the old value back and the reason in a STATUSTEXT, the config untouched
        for name, value, old, why in (
                ("TO_REJOIN", 20.0, 2.0, "rejoin_confirm_s must be below leader_lost_s"),
                ("TO_LDR_STALE", 3.0, 5.0, "read-only"),
                ("TO_LOITER", 1e6, 30.0, "TO_LOITER 1e+06 not in [0.05, 3600]"),
                ("FM_XTRACK_K", 0.0, 0.03, "formation.params: xtrack_gain 0.0 must be > 0"),
                ("FS_LOIT_RAD", 10.0, 120.0, "loiter_radius_m: 10 is not in [20, 5000] (0: the"),
                ("BATT_LOW_PCT", math.nan, 20.0, "not in [0, 100]"),
                ("LIM_MAX_SPD", 80.0, sup.config.limits.max_speed, "read-only")):
            answer, lines = set_(name, value)
            assert answer == pytest.approx(old), name
            assert len(lines) == 1 and lines[0].startswith("refused: "), (name, lines)
            assert why in lines[0], (name, lines)
        assert sup.config.timeouts.rejoin_confirm_s == 2.0
        assert sup.controller.params.xtrack_gain == 0.03  # type: ignore[attr-defined]
        assert sup.gcs.counters["param_refused"] == 7
        # a threshold the rules read: a low-battery limit above the battery returns home
        assert sup.last is not None and sup.last.module is Module.FORMATION
        assert set_("BATT_LOW_PCT", 95.0)[0] == 95.0  # the rig's battery reads 90 %
        flight.run(0.5)
        assert sup.last.module is Module.FAILSAFE, sup.last.decision
    finally:
        rig.close()
        g.close()


def test_a_refused_value_from_the_host_leaves_the_table_as_it_was() -> None:
    from supervisor.gcs.params import Param, ParamTable

    table = ParamTable([Param("A", 1.0, 0.0, 10.0, True)])
    old = table.get("A")
    assert old is not None and table.set("A", 5.0) is None
    table.restore(old)
    assert table.get("A") == old
    with pytest.raises(ValueError, match="taken"):
        table.extend([Param("A", 1.0, 0.0, 1.0, False)])


