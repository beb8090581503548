"""The real-time bench on a ground station (``hil-bench fly --mode realtime --gcs URL
--gcs-key FILE``): three ``supervisor run`` processes on vcan0..vcan2, each with its own
MAVLink link from the ``[gcs]`` section the bench wrote into its config, all to one
pymavlink ``udpin`` ground station on loopback, as QGroundControl listens on 14550.

What it shows: the ground station sees every aircraft under its own system id (aircraft
id + 1) with positions where the bench flies them; a command signed with the fleet's key,
sent to one process through the shared port, is ACCEPTED by that aircraft alone and takes
it home (the bench records its module as failsafe from then on, where collision
avoidance does not override it); an unsigned one to another is DENIED
(each process loaded the key file named in its config). A short flight (wall-clock time under
User-Mode Linux), with the point mass and no leader intent as ``test_realtime_bench.py``.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

# before pymavlink is imported: a connection that started as MAVLink 1 would switch to 2 at
# the first message by making a new parser, which has lost the signing key
os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav
from vcan_tools import require_interface

from hil.realtime import RealtimeBench, RealtimeResult
from hil.scenario import load_scenario
from supervisor.gcs import keys

pytestmark = pytest.mark.vcan

FLIGHT_S = 20.0
#: when, after the flight starts, the ground station sends its two commands
COMMAND_AT_S = 6.0
SIGNED_TARGET, UNSIGNED_TARGET = 2, 1  # aircraft ids: two followers (the leader is 0)


class GroundStation(threading.Thread):
    """A pymavlink ``udpin`` ground station on a free loopback port, read by a thread (the
    bench's run blocks the test's own thread for the whole flight). ``flying`` set: it
    sends, ``COMMAND_AT_S`` later, a signed RETURN_TO_LAUNCH to ``SIGNED_TARGET``'s system
    and an unsigned one to ``UNSIGNED_TARGET``'s."""

    def __init__(self, key: bytes) -> None:
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                               source_component=190, dialect="common")
        self.port: int = self.conn.port.getsockname()[1]
        self.conn.setup_signing(key, sign_outgoing=True,
                                allow_unsigned_callback=lambda _mav, _msg_id: True)
        self.got: list[Any] = []
        self.flying = threading.Event()
        self.stop = threading.Event()
        self.sent_at: float | None = None
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            t_fly: float | None = None
            while not self.stop.is_set():
                m = self.conn.recv_match(blocking=True, timeout=0.2)
                if m is not None and m.get_type() != "BAD_DATA":
                    self.got.append(m)
                if self.flying.is_set() and t_fly is None:
                    t_fly = time.monotonic()
                if t_fly is not None and self.sent_at is None \
                        and time.monotonic() - t_fly >= COMMAND_AT_S:
                    self._command(SIGNED_TARGET + 1, signed=True)
                    self._command(UNSIGNED_TARGET + 1, signed=False)
                    self.sent_at = time.monotonic() - t_fly
        except BaseException as exc:  # shown by the test, not lost in the thread
            self.error = exc
            traceback.print_exc()

    def _command(self, system: int, *, signed: bool) -> None:
        self.conn.mav.signing.sign_outgoing = signed
        self.conn.mav.command_long_send(system, 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0,
                                        0, 0, 0, 0, 0, 0, 0)
        self.conn.mav.signing.sign_outgoing = True

    def close(self) -> None:
        self.stop.set()
        self.join(timeout=5.0)
        self.conn.close()


def test_every_supervisor_process_streams_to_one_ground_station_and_obeys_it(
        tmp_path: Path) -> None:
    for ch in ("vcan0", "vcan1", "vcan2"):
        require_interface(ch)
    key_file = tmp_path / "fleet.key"
    key = keys.generate(key_file)
    ground = GroundStation(key)
    ground.start()
    sc = load_scenario("v3_realtime").with_(fdm="pointmass", leader_intent="off",
                                            duration_s=FLIGHT_S, join_s=0.0)
    t0 = time.monotonic()
    try:
        with RealtimeBench(sc, tmp_path / "run", gcs=f"udpout:127.0.0.1:{ground.port}",
                           gcs_key=key_file) as bench:
            startup = time.monotonic() - t0
            ground.flying.set()
            res: RealtimeResult = bench.run()
            frame = bench.frame
    finally:
        ground.close()
    print(f"start-up {startup:.1f} s, flight {res.wall_s:.1f} s, "
          f"{len(ground.got)} MAVLink messages, commands at {ground.sent_at} s")
    assert ground.error is None, ground.error
    rt = res.realtime
    assert rt.crashes == 0 and rt.exit_codes == {"1": 0, "2": 0, "3": 0}
    for i, name in res.names.items():
        text = (tmp_path / "run" / f"supervisor-{name}.toml").read_text()
        assert "[gcs]" in text and f"system_id = {i + 1}" in text
        # the key was loaded: no "commands are accepted unsigned" warning
        assert "accepted unsigned" not in (tmp_path / "run" / f"supervisor-{name}.log"
                                           ).read_text(errors="replace")

    by_kind: dict[str, list[Any]] = {}
    for m in ground.got:
        by_kind.setdefault(m.get_type(), []).append(m)
    systems = {i + 1 for i in res.names}
    beats = Counter(m.get_srcSystem() for m in by_kind.get("HEARTBEAT", []))
    assert set(beats) == systems, beats
    # 1 Hz from each process, for the flight and its own start-up at least
    assert all(n >= 0.7 * FLIGHT_S for n in beats.values()), beats
    assert all(m.type == mav.MAV_TYPE_FIXED_WING for m in by_kind["HEARTBEAT"])

    positions = by_kind.get("GLOBAL_POSITION_INT", [])
    assert {m.get_srcSystem() for m in positions} == systems
    for m in positions:  # where the bench starts (its frame's origin): 20 s at 20 m/s is 400 m
        e, n, u = frame.to_enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1e3)
        assert math.hypot(e, n) < 1500.0 and abs(u) < 100.0, (e, n, u)
    # each system's last position is its own aircraft's, as the bench flew it
    end = res.samples[-1].t
    for s in (s for s in res.samples if s.t == end):
        last = [m for m in positions if m.get_srcSystem() == s.aircraft + 1][-1]
        e, n, _ = frame.to_enu(last.lat / 1e7, last.lon / 1e7, last.alt / 1e3)
        assert math.hypot(e - s.x, n - s.y) < 100.0, (s.aircraft, e, n, s.x, s.y)

    assert ground.sent_at is not None
    acks = {(m.get_srcSystem(), m.command, m.result) for m in by_kind.get("COMMAND_ACK", [])}
    assert acks == {(SIGNED_TARGET + 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                     mav.MAV_RESULT_ACCEPTED),
                    (UNSIGNED_TARGET + 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                     mav.MAV_RESULT_DENIED)}, acks
    # the one commanded went home (a failsafe module: it may yield to collision avoidance
    # on the way), the others never did
    failsafe = {s.aircraft for s in res.samples if s.module == "failsafe"}
    assert failsafe == {SIGNED_TARGET}, failsafe
    assert min(s.t for s in res.samples
               if s.aircraft == SIGNED_TARGET and s.module == "failsafe") > COMMAND_AT_S - 0.5
    assert all(math.isfinite(s.x) for s in res.samples)
