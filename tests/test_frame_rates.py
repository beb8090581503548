"""Every periodic frame on the bench goes out at its DBC cycle time (issue 11, item 5).

A short point-mass flight of the v3 formation with the radio at the DBC's 10 Hz, logged
per bus (candump format, as ``hil-bench fly --out`` writes): each frame whose DBC
``GenMsgCycleTime`` is set must be within 5 % of it on every bus it appears on.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import can
import cantools
import pytest

from hil.bench import Bench
from hil.scenario import load_scenario

DBC = Path(__file__).resolve().parents[1] / "can_dbc" / "uav_formation.dbc"


def cycle_times() -> dict[int, tuple[str, float]]:
    """Frame id -> (name, cycle time in s) for every frame with a cycle time."""
    db = cantools.database.load_file(str(DBC))
    assert isinstance(db, cantools.database.can.Database)
    out = {}
    for m in db.messages:
        if m.cycle_time:
            out[m.frame_id] = (m.name, m.cycle_time / 1000.0)
    return out


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("rates")
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=30.0, radio_hz=10.0)
    with Bench(sc, log_dir=out) as bench:
        res = bench.run()
    return res.can_logs


def test_every_periodic_frame_is_within_5_percent_of_its_cycle_time(logs: list[Path]) -> None:
    cycles = cycle_times()
    assert len(logs) == 3
    seen: set[str] = set()
    bad = []
    for log in logs:
        stamps: dict[int, list[float]] = defaultdict(list)
        for msg in can.LogReader(str(log)):
            stamps[msg.arbitration_id].append(msg.timestamp)
        for fid, ts in stamps.items():
            if fid not in cycles or len(ts) < 10:
                continue
            name, cycle = cycles[fid]
            seen.add(name)
            period = (ts[-1] - ts[0]) / (len(ts) - 1)
            if abs(period - cycle) > 0.05 * cycle:
                bad.append(f"{log.name} {name}: every {period * 1000:.0f} ms, "
                           f"DBC {cycle * 1000:.0f}")
    assert not bad, bad
    for name in ("AP_Position", "AP_Status", "SUP_Command", "SUP_Status", "SUP_Counters",
                 "SUP_OwnPosition", "SUP_OwnMotion", "RADIO_PeerPosition00",
                 "RADIO_PeerMotion01"):
        assert name in seen, name
