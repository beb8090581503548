"""Issue 12: the MAVLink ground link, with a real pymavlink ground station on loopback UDP.

The supervisor runs lock-step on a virtual CAN bus (``test_fullpath_arbitration.Rig``) with
``[gcs] url = "udpout:127.0.0.1:PORT"``; the test's pymavlink connection listens on PORT as
QGroundControl does, sees the heartbeat and telemetry, and sends commands signed with the
fleet's key, unsigned, or signed with another key.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav
from test_fullpath_arbitration import (
    HOME,
    Rig,
    in_formation_flight,
)

from supervisor.assembly import assemble
from supervisor.config import ConfigProblems, parse_config
from supervisor.formation.spec import FormationSpec
from supervisor.gcs import keys
from supervisor.gcs import telemetry as tm
from supervisor.gcs.commands import CMD_AGENT, CMD_LEADER, map_command
from supervisor.gcs.link import GcsLink
from supervisor.gcs.settings import GcsSettings
from supervisor.gcs.station import GroundStation
from supervisor.model import Mode, Module, SupState

DATA = Path(__file__).resolve().parents[1] / "supervisor" / "data"
AIRCRAFT = 1  # the Rig's aircraft; MAVLink system id 2 by default


def raw(**gcs: Any) -> dict[str, Any]:
    return {"aircraft": {"name": "2", "id": AIRCRAFT, "home": list(HOME)},
            "can": {"interface": "virtual"}, "gcs": gcs}


# ================================================================ config and pure parts
def test_gcs_is_off_by_default_with_system_id_from_the_aircraft_id() -> None:
    cfg = parse_config({"aircraft": {"name": "a", "id": 4, "home": list(HOME)}}, Path("x.toml"))
    assert not cfg.gcs.enabled
    cfg = parse_config(raw(enabled=True, url="udpin:0.0.0.0:14550"), Path("x.toml"))
    assert cfg.gcs.enabled and cfg.gcs.system_id == AIRCRAFT + 1 and cfg.gcs.component_id == 1
    assert parse_config(raw(system_id=42), Path("x.toml")).gcs.system_id == 42


@pytest.mark.parametrize(("section", "key"), [
    ({"url": "udpout:groundstation:14550"}, "gcs.url"),  # a name would be resolved: blocks
    ({"url": "tcp:1.2.3.4:5760"}, "gcs.url"),
    ({"url": "serial:/dev/ttyAMA0:12345"}, "gcs.url"),
    ({"url": "udpout:127.0.0.1:0"}, "gcs.url"),
    ({"system_id": 0}, "gcs.system_id"),
    ({"rates": {"heartbeat": -1}}, "gcs.rates.heartbeat"),
    ({"rates": {"wind": 1}}, "gcs.rates.wind"),
    ({"max_commands_per_tick": 0}, "gcs.max_commands_per_tick"),
    ({"key_file": "/nonexistent/key"}, "gcs.key_file"),
    ({"colour": "red"}, "gcs.colour"),
])
def test_bad_gcs_settings_are_one_line_naming_file_and_key(section: dict[str, Any],
                                                            key: str) -> None:
    with pytest.raises(ConfigProblems) as exc:
        parse_config(raw(**section), Path("sup.toml"))
    (line,) = exc.value.problems
    assert line.startswith(f"sup.toml: {key}"), line


def test_a_key_file_readable_by_others_or_not_a_key_is_refused(tmp_path: Path) -> None:
    good = tmp_path / "fleet.key"
    key = keys.generate(good)
    assert good.stat().st_mode & 0o777 == 0o600 and len(key) == 32
    cfg = parse_config(raw(key_file=str(good)), tmp_path / "sup.toml")
    assert assemble(cfg).gcs_key == key
    good.chmod(0o644)
    with pytest.raises(ConfigProblems, match=r"sup.toml: gcs.key_file: .*must be 0600"):
        assemble(cfg)
    bad = tmp_path / "short.key"
    bad.write_text("abcd\n")
    bad.chmod(0o600)
    with pytest.raises(ConfigProblems, match="has 2 bytes"):
        assemble(parse_config(raw(key_file=str(bad)), tmp_path / "sup.toml"))
    with pytest.raises(FileExistsError):
        keys.generate(good)  # never overwrites the fleet's key


@pytest.mark.parametrize(("command", "param1", "expected"), [
    (mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0.0, ("return-home", 0, mav.MAV_RESULT_ACCEPTED)),
    (CMD_AGENT, 0.0, ("agent-off", 0, mav.MAV_RESULT_ACCEPTED)),
    (CMD_AGENT, 1.0, ("agent-on", 0, mav.MAV_RESULT_ACCEPTED)),
    (CMD_AGENT, 0.5, (None, 0, mav.MAV_RESULT_DENIED)),
    (CMD_AGENT, math.nan, (None, 0, mav.MAV_RESULT_DENIED)),
    (mav.MAV_CMD_USER_2, 0.0, ("resume", 0, mav.MAV_RESULT_ACCEPTED)),
    (mav.MAV_CMD_USER_3, 2.0, ("change-formation", 2, mav.MAV_RESULT_ACCEPTED)),
    (mav.MAV_CMD_USER_3, -1.0, (None, 0, mav.MAV_RESULT_DENIED)),
    (CMD_LEADER, 3.0, ("change-leader", 3, mav.MAV_RESULT_ACCEPTED)),
    (CMD_LEADER, 16.0, (None, 0, mav.MAV_RESULT_DENIED)),
    (CMD_LEADER, math.inf, (None, 0, mav.MAV_RESULT_DENIED)),
    (mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, (None, 0, mav.MAV_RESULT_UNSUPPORTED)),
])
def test_command_long_maps_to_operator_commands(command: int, param1: float,
                                                expected: tuple[Any, ...]) -> None:
    m = map_command(command, param1)
    assert (m.command, m.argument, m.result) == expected
    assert (m.reason != "") == (m.command is None)


def snapshot(state: SupState = SupState.ACTIVE, **own: Any) -> tm.Snapshot:
    o = dict(lat_deg=48.1, lon_deg=11.5, alt_m=600.0, relative_alt_m=100.0,
             ground_speed=20.0, course=math.radians(90.0), vertical_speed=1.5, airspeed=21.0,
             roll=0.1, pitch=0.05, heading=math.radians(95.0), battery_percent=77.0,
             battery_voltage=15.9)
    o.update(own)
    return tm.Snapshot(now=12.5, state=state, mode="maintain", mode_code=2, module="formation",
                       reason="", own=tm.Own(**o))


def test_telemetry_messages_carry_mavlink_units() -> None:
    hb = tm.heartbeat(snapshot())
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == (
        mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_GENERIC, 2, mav.MAV_STATE_ACTIVE)
    assert tm.heartbeat(snapshot(SupState.FAILSAFE)).system_status == mav.MAV_STATE_CRITICAL
    p = tm.global_position_int(snapshot())
    assert p is not None
    assert (p.time_boot_ms, p.lat, p.lon, p.alt, p.relative_alt) == (
        12500, 481_000_000, 115_000_000, 600_000, 100_000)
    assert (p.vx, p.vy, p.vz, p.hdg) == (0, 2000, -150, 9500)
    b = tm.battery_status(snapshot())
    assert (b.battery_remaining, b.voltages[0], b.voltages[1]) == (77, 15900, 0xFFFF)
    unknown = tm.battery_status(snapshot(battery_percent=-1.0, battery_voltage=math.nan))
    assert (unknown.battery_remaining, unknown.voltages[0]) == (-1, 0xFFFF)
    # hostile numbers from the bus never make an unpackable message
    for msg in (tm.global_position_int(snapshot(lat_deg=math.nan, alt_m=1e30)),
                tm.vfr_hud(snapshot(airspeed=math.inf)), tm.sys_status(snapshot())):
        assert msg is not None
        msg.pack(mav.MAVLink(None))


def test_statustext_is_rate_limited_and_cut_to_fifty_characters() -> None:
    lim = tm.TextLimiter(2.0)
    assert [lim.allow(0.0) for _ in range(6)] == [True] * 4 + [False] * 2
    assert lim.allow(0.5) and not lim.allow(0.5)
    assert lim.dropped == 3
    text = tm.statustext(mav.MAV_SEVERITY_INFO, "x" * 80).text
    assert len(text) == 50 and text.endswith("~")


# ============================================================ the link with a dead radio
def test_an_absent_radio_is_one_counted_fault_retried_with_backoff_never_blocking(
        caplog: pytest.LogCaptureFixture) -> None:
    link = GcsLink(GcsSettings(url="serial:/dev/nonexistent-radio:57600", backoff_min_s=0.5,
                               backoff_max_s=2.0))
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    t0 = time.perf_counter()
    for i in range(100):  # 10 s of ticks at 10 Hz
        now = i * 0.1
        assert link.poll(now) == []
        assert not link.send(tm.heartbeat(snapshot()), now)
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.5, elapsed  # 100 ticks: no tick waited for the radio
    # first try, then back-off 0.5, 1, 2, 2, ... s: far fewer attempts than ticks
    assert 4 <= link.reconnect.attempts <= 7, link.reconnect.attempts
    # every failed open is a counted fault: the first and each reopen of the outage
    assert link.counters["link_faults"] == link.reconnect.attempts + 1
    down = [r for r in caplog.records if "down" in r.getMessage()]
    assert len(down) == 1, [r.getMessage() for r in caplog.records]
    assert "ground link serial:/dev/nonexistent-radio:57600 down" in down[0].getMessage()


# ============================================================== a real ground station
class Ground:
    """The test's ground station: a pymavlink ``udpin`` connection on a free port."""

    def __init__(self, key: bytes | None = None, system: int = 255) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=system,
                                               source_component=190, dialect="common")
        self.port = self.conn.port.getsockname()[1]
        if key is not None:
            # a station with the wrong key cannot check the aircraft's signatures: it reads
            # them anyway, to see its command answered
            self.conn.setup_signing(key, sign_outgoing=True,
                                    allow_unsigned_callback=lambda _mav, _msg_id: True)
        self.got: list[Any] = []

    def drain(self) -> list[Any]:
        out = []
        while (m := self.conn.recv_match(blocking=False)) is not None:
            if m.get_type() != "BAD_DATA":
                out.append(m)
        self.got.extend(out)
        return out

    def command(self, target: int, command: int, param1: float = 0.0) -> None:
        self.conn.mav.command_long_send(target, 1, command, 0, param1, 0, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self.conn.close()


@pytest.fixture
def fleet_key(tmp_path: Path) -> tuple[Path, bytes]:
    path = tmp_path / "fleet.key"
    return path, keys.generate(path)


@pytest.fixture
def ground() -> Iterator[Ground]:
    g = Ground()
    yield g
    g.close()


def make_rig(v3: FormationSpec, port: int, key_file: Path | None) -> Rig:
    gcs: dict[str, Any] = {"enabled": True, "url": f"udpout:127.0.0.1:{port}",
                           "rates": {"global_position_int": 10, "battery_status": 1}}
    if key_file is not None:
        gcs["key_file"] = str(key_file)
    return Rig(formation=v3, extra={"gcs": gcs})


def statustexts(msgs: list[Any]) -> list[str]:
    """The STATUSTEXT lines in ``msgs``, MAVLink 2 chunks (same ``id``) put back together."""
    out: list[str] = []
    pending: dict[tuple[int, int], int] = {}  # (system, id) -> index in out
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        key = (m.get_srcSystem(), m.id)
        if m.id == 0 or m.chunk_seq == 0 or key not in pending:
            out.append(m.text)
            if m.id != 0:
                pending[key] = len(out) - 1
        else:
            out[pending[key]] += m.text
    return out


def test_a_long_statustext_goes_in_chunks_that_join_up_again() -> None:
    packer = mav.MAVLink(None, srcSystem=2, srcComponent=1)
    for n in (49, 50, 51, 100, 150, 400):
        text = "".join(chr(ord("a") + i % 26) for i in range(n))
        chunks = tm.statustext_chunks(mav.MAV_SEVERITY_INFO, text, 7)
        parsed = [mav.MAVLink(None).parse_char(c.pack(packer)) for c in chunks]
        assert len(chunks) == (1 if n <= 50 else min(4, n // 50 + 1)), n
        assert all(p.id == (0 if n <= 50 else 7) for p in parsed)
        assert [p.chunk_seq for p in parsed] == list(range(len(parsed)))
        joined = statustexts(parsed)
        assert len(joined) == 1
        assert joined[0] == (text if n < 200 else text[:198] + "~"), n


def acks(msgs: list[Any]) -> list[tuple[int, int]]:
    return [(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"]


def test_a_ground_station_sees_the_aircraft_and_its_telemetry(v3: FormationSpec,
                                                              ground: Ground) -> None:
    rig = make_rig(v3, ground.port, None)
    try:
        flight = in_formation_flight(rig)
        flight.run(2.0)
        msgs = ground.drain()
    finally:
        rig.close()
    kinds: dict[str, list[Any]] = {}
    for m in msgs:
        kinds.setdefault(m.get_type(), []).append(m)
    hbs = kinds["HEARTBEAT"]
    assert 2 <= len(hbs) <= 3  # 1 Hz over 2 s
    hb = hbs[-1]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (AIRCRAFT + 1, 1)
    assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_FIXED_WING, mav.MAV_AUTOPILOT_GENERIC)
    assert hb.system_status == mav.MAV_STATE_ACTIVE
    assert hb.custom_mode == rig.sup.codes.mode[Mode.MAINTAIN]  # type: ignore[union-attr]
    assert 15 <= len(kinds["GLOBAL_POSITION_INT"]) <= 21  # 10 Hz
    pos = kinds["GLOBAL_POSITION_INT"][-1]
    assert abs(pos.lat / 1e7 - HOME[0]) < 0.01 and abs(pos.lon / 1e7 - HOME[1]) < 0.01
    assert kinds["BATTERY_STATUS"][-1].battery_remaining == 90
    assert "VFR_HUD" in kinds and "SYS_STATUS" in kinds and "ATTITUDE" in kinds
    texts = [m.text for m in kinds.get("STATUSTEXT", [])]
    assert any("active maintain/formation" in t for t in texts), texts


def test_a_signed_command_is_executed_and_an_unsigned_or_wrongly_signed_one_refused(
        v3: FormationSpec, fleet_key: tuple[Path, bytes]) -> None:
    key_file, key = fleet_key
    signed = Ground(key)
    unsigned = Ground(system=254)
    stranger = Ground(bytes(range(32)), system=253)
    rigs = [make_rig(v3, g.port, key_file) for g in (signed, unsigned, stranger)]
    try:
        flights = [in_formation_flight(r) for r in rigs]
        for f in flights:
            f.run(0.6)
        for g in (signed, unsigned, stranger):
            g.drain()  # the link's address is known to each ground station now
            g.command(AIRCRAFT + 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        for f in flights:
            f.run(0.6)
        sups = [r.sup for r in rigs]
        assert all(s is not None and s.gcs is not None for s in sups)
        # the signed one: ACCEPTED and flying home, through the operator-command rules
        assert acks(signed.drain()) == [(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH,
                                         mav.MAV_RESULT_ACCEPTED)]
        assert sups[0].last.module is Module.FAILSAFE  # type: ignore[union-attr]
        assert sups[0].gcs.refused_signature == 0  # type: ignore[union-attr]
        # unsigned and wrongly signed: DENIED, counted, said, and nothing changed
        for g, s, counter in ((unsigned, sups[1], "unsigned"),
                              (stranger, sups[2], "bad_signature")):
            got = g.drain()
            assert acks(got) == [(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_RESULT_DENIED)]
            assert s.last.module is Module.FORMATION  # type: ignore[union-attr]
            assert s.gcs.counters[counter] == 1  # type: ignore[union-attr]
            assert any(m.get_type() == "STATUSTEXT" and "refused" in m.text for m in got)
            sys_status = [m for m in got if m.get_type() == "SYS_STATUS"]
            assert sys_status and sys_status[-1].errors_count1 == 1
    finally:
        for r in rigs:
            r.close()
        for g in (signed, unsigned, stranger):
            g.close()


def test_a_replayed_signed_command_is_refused(v3: FormationSpec,
                                              fleet_key: tuple[Path, bytes]) -> None:
    """The bytes of a signed agent-off, sent again: pymavlink's timestamp check refuses it."""
    key_file, key = fleet_key
    g = Ground(key)
    rig = make_rig(v3, g.port, key_file)
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        g.drain()
        msg = g.conn.mav.command_long_encode(AIRCRAFT + 1, 1, CMD_AGENT, 0, 0, 0, 0, 0, 0, 0, 0)
        wire = msg.pack(g.conn.mav)
        for addr in g.conn.clients:
            g.conn.port.sendto(wire, addr)
        flight.run(0.3)
        assert rig.sup is not None and rig.sup.gcs is not None
        assert not rig.sup.agent_enabled
        assert acks(g.drain()) == [(CMD_AGENT, mav.MAV_RESULT_ACCEPTED)]
        flight.run(0.3)
        for addr in g.conn.clients:  # the same bytes again, later
            g.conn.port.sendto(wire, addr)
        g.command(AIRCRAFT + 1, CMD_AGENT, 1.0)  # and a fresh, signed agent-on: honoured
        flight.run(0.3)
        assert acks(g.drain()) == [(CMD_AGENT, mav.MAV_RESULT_DENIED),
                                   (CMD_AGENT, mav.MAV_RESULT_ACCEPTED)]
        assert rig.sup.gcs.counters["bad_signature"] == 1
        assert rig.sup.agent_enabled
    finally:
        rig.close()
        g.close()


def test_a_flood_of_commands_and_garbage_never_reaches_the_rules_whole(
        v3: FormationSpec, ground: Ground) -> None:
    rig = make_rig(v3, ground.port, None)
    try:
        flight = in_formation_flight(rig)
        flight.run(0.6)
        ground.drain()
        (addr,) = ground.conn.clients
        # noise without a MAVLink start byte (a frame that starts and is cut off eats what
        # follows it on a stream: test_one_tick_forwards... has one)
        noise = bytes(b for b in range(256) if b not in (0xFD, 0xFE))
        for i in range(200):
            ground.conn.port.sendto(noise[i % 200:i % 200 + 25], addr)
        for _ in range(10):
            ground.command(AIRCRAFT + 1, mav.MAV_CMD_USER_3, 99.0)  # unknown formation
        t0 = time.perf_counter()
        flight.run(0.3)  # three ticks read at most 3 * 32 messages: the garbage first
        elapsed = time.perf_counter() - t0
        assert rig.sup is not None and rig.sup.gcs is not None
        link = rig.sup.gcs.link
        assert 0 < link.counters["bad_data"] + link.counters["rx"] <= 3 * 32
        assert acks(ground.drain()) == []
        flight.run(3.0)  # then the rest, and the commands
        c = rig.sup.gcs.counters
        results = [r for _, r in acks(ground.drain())]
        assert len(results) == 10
        # 99 is a whole number: the rules get it and refuse it (no such formation)
        assert results.count(mav.MAV_RESULT_TEMPORARILY_REJECTED) == c["flood"]
        assert c["commands"] + c["flood"] == 10 and c["commands"] >= 4
        assert link.counters["bad_data"] >= 100
        assert rig.sup.last is not None and rig.sup.last.module is Module.FORMATION
        assert elapsed < 2.0, elapsed
    finally:
        rig.close()


def test_a_dead_ground_endpoint_does_not_stop_the_tick(v3: FormationSpec) -> None:
    """Nobody listens on the port (ICMP unreachable comes back): the aircraft flies on."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    rig = make_rig(v3, port, None)
    try:
        flight = in_formation_flight(rig)
        t0 = time.perf_counter()
        flight.run(3.0)
        elapsed = time.perf_counter() - t0
        assert rig.sup is not None and rig.sup.gcs is not None
        assert rig.sup.last is not None and rig.sup.last.module is Module.FORMATION
        assert rig.sup.gcs.link.counters["tx"] > 30
        assert elapsed < 5.0, elapsed
    finally:
        rig.close()


def test_supervisor_gcs_keygen_writes_a_key_once(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from supervisor.cli.main import main

    path = tmp_path / "fleet.key"
    assert main(["gcs", "keygen", str(path)]) == 0
    assert len(keys.load(path)) == 32
    assert main(["gcs", "keygen", str(path)]) == 2
    assert "not overwriting" in capsys.readouterr().err


def test_the_serial_radio_through_a_pty_unplugged_and_plugged_back(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """A telemetry radio is a serial port: a pseudo-terminal pair stands in for it (pyserial
    opens the slave through a stable symlink, as udev names a radio /dev/serial/by-id/...)."""
    caplog.set_level(logging.WARNING, logger="supervisor.gcs")
    radio = tmp_path / "radio"
    ground = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = ground.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def plug() -> int:
        master, slave = os.openpty()
        if radio.is_symlink():
            radio.unlink()
        radio.symlink_to(os.ttyname(slave))
        os.close(slave)
        return master

    master = plug()
    link = GcsLink(GcsSettings(url=f"serial:{radio}:57600", backoff_min_s=0.5))
    try:
        assert link.poll(0.0) == [] and link.up
        os.write(master, hb.pack(ground))
        got = link.poll(0.1)
        assert [m.get_type() for m in got] == ["HEARTBEAT"]
        assert got[0].get_srcSystem() == 255
        assert link.send(tm.heartbeat(snapshot()), 0.1)
        out = mav.MAVLink(None).parse_buffer(os.read(master, 1024))
        assert out is not None and out[0].get_type() == "HEARTBEAT"
        # unplugged: the next read fails, one fault, one line, no exception
        os.close(master)
        assert link.poll(0.2) == [] and not link.up
        assert link.counters["link_faults"] == 1
        assert link.poll(0.3) == []  # within the back-off: not even tried
        assert link.reconnect.attempts == 0
        # plugged back: reopened when the back-off is over, and heard
        master = plug()
        assert link.poll(0.8) == [] and link.up
        os.write(master, hb.pack(ground))
        assert [m.get_type() for m in link.poll(0.9)] == ["HEARTBEAT"]
        assert not link.reconnect.in_outage
        lines = [r.getMessage() for r in caplog.records]
        assert sum("down" in line for line in lines) == 1, lines
        assert sum("back after" in line for line in lines) == 1, lines
    finally:
        link.close()
        os.close(master)


def test_parameters_list_and_set_with_range_checks_and_autopilot_version(
        v3: FormationSpec, fleet_key: tuple[Path, bytes]) -> None:
    key_file, key = fleet_key
    g = Ground(key)
    watcher = Ground(system=254)  # no key: may read, may not set
    rig = make_rig(v3, g.port, key_file)
    sysid = AIRCRAFT + 1
    try:
        assert rig.sup is not None and rig.sup.gcs is not None
        flight = in_formation_flight(rig)
        flight.run(0.6)
        g.drain()
        g.conn.mav.param_request_list_send(sysid, 1)
        g.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        flight.run(0.2)
        got = g.drain()
        values = {m.param_id: m for m in got if m.get_type() == "PARAM_VALUE"}
        assert len(values) == values["GCS_RATE_POS"].param_count > 8  # and the settings
        assert values["GCS_RATE_POS"].param_value == 10.0
        assert values["GCS_SIGNING"].param_value == 1.0
        (version,) = [m for m in got if m.get_type() == "AUTOPILOT_VERSION"]
        assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # QGC: use _INT
        assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE  # both ways
        assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        assert version.uid == sysid

        def set_(station: Ground, name: str, value: float) -> list[Any]:
            station.conn.mav.param_set_send(sysid, 1, name.encode(), value,
                                            mav.MAV_PARAM_TYPE_REAL32)
            flight.run(0.2)
            return [m for m in station.drain() if m.get_type() == "PARAM_VALUE"]

        # in range and signed: set, answered with the new value, and in force
        (answer,) = set_(g, "GCS_RATE_POS", 2.0)
        assert (answer.param_id, answer.param_value) == ("GCS_RATE_POS", 2.0)
        flight.run(2.0)
        n = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in g.drain())
        assert 3 <= n <= 5, n  # 2 Hz over 2 s, not 10 Hz
        # out of range, not finite, read-only: refused, answered with the value that stays
        for name, value, stays in (("GCS_RATE_POS", 500.0, 2.0),
                                   ("GCS_RATE_POS", math.nan, 2.0),
                                   ("GCS_SYSID", 7.0, float(sysid))):
            (answer,) = set_(g, name, value)
            assert answer.param_value == stays, (name, value)
        assert rig.sup.gcs.counters["param_refused"] == 3
        # unsigned, from another station on the link: refused and counted, the value stays
        (addr,) = g.conn.clients  # the aircraft's address, as the first station heard it
        watcher.conn.port.sendto(
            watcher.conn.mav.param_set_encode(sysid, 1, b"GCS_RATE_POS", 10.0,
                                              mav.MAV_PARAM_TYPE_REAL32).pack(watcher.conn.mav),
            addr)
        flight.run(0.2)
        assert rig.sup.gcs.counters["unsigned"] == 1
        assert rig.sup.gcs.params.get("GCS_RATE_POS").value == 2.0  # type: ignore[union-attr]
    finally:
        rig.close()
        g.close()
        watcher.close()


def test_one_tick_forwards_at_most_max_commands_and_counts_hostile_frames() -> None:
    """Ten commands in one tick: four reach the rules, six are told to wait; a message id
    no dialect knows and a truncated frame are counted, not raised."""
    g = Ground()
    station = GroundStation(GcsSettings(enabled=True, url=f"udpout:127.0.0.1:{g.port}",
                                        system_id=AIRCRAFT + 1))
    try:
        station.publish(snapshot())
        station.receive(0.0)  # opens the link
        station.publish(snapshot())
        time.sleep(0.05)
        g.drain()
        (addr,) = g.conn.clients
        unknown = bytearray(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(g.conn.mav))
        unknown[7:10] = (60000).to_bytes(3, "little")  # a message id nobody defined
        g.conn.port.sendto(bytes(unknown), addr)
        for _ in range(10):
            g.command(AIRCRAFT + 1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        g.conn.port.sendto(bytes(unknown[:6]), addr)  # cut off
        time.sleep(0.05)
        ops = station.receive(0.1)
        assert [op.command for op in ops] == ["return-home"] * 4
        assert len({op.seq for op in ops}) == 4  # each its own sequence number
        assert station.counters["flood"] == 6
        time.sleep(0.05)
        results = [r for _, r in acks(g.drain())]
        assert results == [mav.MAV_RESULT_ACCEPTED] * 4 + [
            mav.MAV_RESULT_TEMPORARILY_REJECTED] * 6
        assert station.counters["ignored"] == 1  # the unknown id, parsed as UNKNOWN_60000
        station.receive(0.2)
        bad_crc = bytearray(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(g.conn.mav))
        bad_crc[-1] ^= 0xFF
        g.conn.port.sendto(bytes(bad_crc), addr)  # completes the cut frame: garbage
        time.sleep(0.05)
        station.receive(0.3)
        c = station.link.counters
        assert c["bad_data"] + c["parse_errors"] >= 1, c
    finally:
        station.close()
        g.close()


def test_the_bench_streams_every_aircraft_to_one_ground_station(ground: Ground) -> None:
    """``hil-bench fly --gcs``: one system id per bench aircraft, at its position; a
    return-to-launch sent to one of them is accepted and only that one goes home."""
    from hil.bench import Bench
    from hil.scenario import load_scenario

    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=8.0)
    with Bench(sc, gcs=f"udpout:127.0.0.1:{ground.port}", pace=False) as bench:
        samples: list[Any] = []
        for k in range(40):  # 4 s
            bench.step(k, samples)
        ground.drain()
        target = min(bench.supervisors) + 1  # the first aircraft's system id
        ground.command(target, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
        for k in range(40, 60):
            bench.step(k, samples)
        got = ground.drain()
        modules = {i: s.last.module for i, s in bench.supervisors.items() if s.last}
    systems = {m.get_srcSystem() for m in ground.got if m.get_type() == "HEARTBEAT"}
    assert systems == {i + 1 for i in bench.supervisors}
    for m in ground.got:
        if m.get_type() == "GLOBAL_POSITION_INT":
            assert abs(m.lat / 1e7 - sc.lat) < 0.05 and abs(m.lon / 1e7 - sc.lon) < 0.05
    assert acks(got) == [(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_RESULT_ACCEPTED)]
    assert modules[target - 1] is Module.FAILSAFE, modules
    assert all(m is not Module.FAILSAFE for i, m in modules.items() if i != target - 1)


def test_a_message_the_handlers_choke_on_is_counted_not_raised(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    settings = GcsSettings(enabled=True, url="udpout:127.0.0.1:9", system_id=2)
    link = GcsLink(settings)
    odd = mav.MAVLink_command_long_message(2, 1, 20, 0, 0, 0, 0, 0, 0, 0, 0)
    odd.command = "twenty"  # no field of a parsed message is this, but a bug could make it
    good = mav.MAVLink_command_long_message(2, 1, 20, 0, 0, 0, 0, 0, 0, 0, 0)
    monkeypatch.setattr(link, "poll", lambda now: [odd, odd, good])
    station = GroundStation(settings, link=link)
    caplog.set_level(logging.ERROR, logger="supervisor.gcs")
    ops = station.receive(1.0)
    assert [op.command for op in ops] == ["return-home"]  # the good one behind still counts
    assert station.counters["handler_errors"] == 2
    assert len([r for r in caplog.records if "not handled" in r.getMessage()]) == 1
