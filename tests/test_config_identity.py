"""Configuration identity (issue 13, item 3): every supervisor broadcasts which formation and
mission it flies (``SUP_OwnConfig``), a peer flying others is reported (fault, log,
counter), and the shipped rules keep a follower whose leader differs out of the formation."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from hil.bench import Bench, deployed_formation
from hil.metrics import compute_metrics
from hil.scenario import parse_scenario
from supervisor.errors import FrameError, ScenarioError
from supervisor.fleet.identity import NONE, ConfigId, ConfigWatch, formation_hash, mission_hash
from supervisor.formation.spec import parse_formation
from supervisor.formation.templates import make_formation
from supervisor.io.contract import Contract
from supervisor.navigation.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "hil" / "scenarios" / "missions"


def test_the_hash_is_of_what_is_flown_not_of_the_file() -> None:
    f = make_formation("v", 3, 40.0)
    # the same formation written out and read back (another layout, same content)
    again = parse_formation(f.to_json().replace("  ", "    "), "<again>")
    assert formation_hash(again) == formation_hash(f)
    assert formation_hash(replace(f, description="edited")) == formation_hash(f)
    assert formation_hash(make_formation("v", 3, 45.0)) != formation_hash(f)
    assert formation_hash(make_formation("line_astern", 3, 40.0)) != formation_hash(f)
    assert formation_hash(None) == NONE and mission_hash(None) == NONE
    m = load_mission(next(MISSIONS.glob("*.toml")))
    assert mission_hash(replace(m, name="renamed", notes=("x",))) == mission_hash(m)
    assert mission_hash(replace(m, waypoints=m.waypoints[:-1])) != mission_hash(m)
    cid = ConfigId.of(f, m)
    assert 0 < cid.formation < 2 ** 24 and 0 < cid.mission < 2 ** 24
    assert ConfigId.from_values(cid.values()) == cid


def test_sup_own_config_goes_through_the_contract_with_e2e() -> None:
    c = Contract.load()
    cid = ConfigId(0xABCDEF, 0x123456)
    frame_id, data = c.encode("SUP_OwnConfig", cid.values())
    assert frame_id == 0x1F3
    spec, values = c.decode(frame_id, data)
    assert spec.name == "SUP_OwnConfig" and ConfigId.from_values(values) == cid
    peer_id, data = c.encode("RADIO_PeerConfig05", cid.values())
    assert peer_id == 0x265
    with pytest.raises(FrameError):  # a bad CRC
        c.decode(peer_id, bytes([data[0] ^ 0xFF]) + data[1:])


def test_the_watch_says_a_mismatch_once_and_when_it_is_mended(
        caplog: pytest.LogCaptureFixture) -> None:
    own = ConfigId(1, 2)
    w = ConfigWatch(own, 0)
    assert w.verdict(3) == "unknown"
    with caplog.at_level(logging.INFO, logger="supervisor.fleet.identity"):
        for _ in range(50):
            assert w.update({3: ConfigId(1, 9), 4: own}) == {3}
        assert w.verdict(3) == "different" and w.verdict(4) == "same"
        assert w.update({3: own}) == set()
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2, lines
    assert "peer 3 flies another configuration: mission 000009 (this aircraft 000002)" \
        in lines[0]
    assert "peer 3 flies this aircraft's configuration" in lines[1]
    assert w.counters["config_mismatch_seen"] == 1


def _scenario(faults: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "name": "config", "duration_s": 40.0, "seed": 3, "algorithm": "predictive",
        "join_s": 10.0, "fdm": "pointmass",
        "formation": {"template": "v", "count": 3, "spacing": 40.0, "personal_space": 20.0,
                      "emergency_space": 10.0},
        "start": {"lat": 45.27, "lon": 27.96, "alt": 300.0, "heading_deg": 45.0,
                  "speed": 20.0, "start_error_m": 5.0},
        "leader": {"legs": [{"heading_deg": 45.0, "duration_s": 40.0}]},
        "faults": faults,
    }


def _fly(faults: list[dict[str, Any]]) -> tuple[dict[str, Any], dict[int, Any]]:
    sc = parse_scenario(_scenario(faults), "<test_config_identity>")
    with Bench(sc) as bench:
        res = bench.run()
        sups = {i: (s.status_values(s.last), s.last.decision, dict(s.config_watch.counters),
                    {p: s.config_watch.verdict(p) for p in s.state.peers})
                for i, s in bench.supervisors.items() if s.last is not None}
    return compute_metrics(res), sups


def test_a_follower_with_another_formation_does_not_join_and_says_so() -> None:
    m, sups = _fly([{"kind": "config_mismatch", "at_s": 0.0, "aircraft": 2}])
    status, decision, counters, verdicts = sups[2]
    assert status["FaultConfigMismatch"] == 1
    assert decision.rule == "config-mismatch-no-join" and "not joining" in decision.reason
    assert counters["config_mismatch_seen"] == 2 and verdicts == {0: "different",
                                                                  1: "different"}
    odd = m["aircraft"]["3"]
    assert odd["mode_percent"]["synchronization"] + odd["mode_percent"]["maintain"] == 0.0
    assert odd["mode_percent"]["failsafe"] > 80.0
    # the leader and the other follower fly on (the follower keeps its slot), and report it
    assert m["aircraft"]["2"]["mode_percent"]["maintain"] > 50.0
    assert sups[1][0]["FaultConfigMismatch"] == 1 and sups[0][0]["FaultConfigMismatch"] == 1
    assert sups[1][3] == {0: "same", 2: "different"}
    assert m["min_separation_m"] > 20.0


def test_the_same_configuration_everywhere_is_no_fault() -> None:
    m, sups = _fly([])
    for status, _, counters, verdicts in sups.values():
        assert status["FaultConfigMismatch"] == 0
        assert counters["config_mismatch_seen"] == 0
        assert set(verdicts.values()) == {"same"}
    assert m["aircraft"]["3"]["mode_percent"]["maintain"] > 50.0


def test_the_fault_scales_only_that_aircrafts_formation() -> None:
    sc = parse_scenario(_scenario([{"kind": "config_mismatch", "at_s": 0.0, "aircraft": 1,
                                    "value": 1.5}]), "<t>")
    f = make_formation("v", 3, 40.0)
    assert deployed_formation(sc, f, 0) is f
    g = deployed_formation(sc, f, 1)
    assert formation_hash(g) != formation_hash(f)
    assert all(abs(g.slots[n].distance - 1.5 * s.distance) < 1e-9 for n, s in f.slots.items())


@pytest.mark.parametrize(("fault", "says"), [
    ({"kind": "config_mismatch", "at_s": 5.0, "aircraft": 1}, "at_s must be 0"),
    ({"kind": "config_mismatch", "at_s": 0.0, "aircraft": 1, "value": 1.0},
     "would be the same formation"),
    ({"kind": "config_mismatch", "at_s": 0.0}, "aircraft: required"),
    ({"kind": "config_mismatch", "at_s": 0.0, "aircraft": 1, "until_s": 9.0},
     "until_s: not a key"),
])
def test_a_bad_config_mismatch_fault_is_one_line(fault: dict[str, Any], says: str) -> None:
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(_scenario([fault]), "<t>")
    assert says in str(ei.value)
