"""``supervisor doctor``: the ip -json parser on canned output, and a live run on a virtual bus."""

from __future__ import annotations

import io
import json
import threading
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from supervisor.cli import cmd_doctor as doc
from supervisor.cli.main import main
from supervisor.io.contract import Contract

# What `ip -details -statistics -json link show can0` prints for a Raspberry Pi with an
# MCP2515 HAT (8 MHz crystal, so 500 kbit/s lands on a 0.750 sample point), brought up by
# systemd-networkd with RestartSec=100ms, after some bus trouble.
IP_CAN0 = """[{"ifindex":3,"ifname":"can0","flags":["NOARP","UP","LOWER_UP","ECHO"],"mtu":16,
"qdisc":"pfifo_fast","operstate":"UP","linkmode":"DEFAULT","group":"default","txqlen":10,
"link_type":"can","promiscuity":0,"allmulti":0,"min_mtu":0,"max_mtu":0,
"linkinfo":{"info_kind":"can","info_data":{"ctrlmode":[],"state":"ERROR-ACTIVE",
"berr_counter":{"tx":0,"rx":0},"restart_ms":100,"bittiming":{"bitrate":500000,
"sample_point":"0.750","tq":250,"prop_seg":2,"phase_seg1":3,"phase_seg2":2,"sjw":1,"brp":1},
"bittiming_const":{"name":"mcp251x","tseg1":{"min":3,"max":16},"tseg2":{"min":2,"max":8},
"sjw":{"min":1,"max":4},"brp":{"min":1,"max":64},"brp_inc":1},"clock":4000000},
"info_xstats":{"restarts":2,"bus_error":0,"arbitration_lost":0,"error_warning":3,
"error_passive":2,"bus_off":2}},"num_tx_queues":1,"num_rx_queues":1,"gso_max_size":65536,
"gso_max_segs":65535,"parentbus":"spi","parentdev":"spi0.0",
"stats64":{"rx":{"bytes":952416,"packets":119052,"errors":0,"dropped":41,"over_errors":7,
"multicast":0},"tx":{"bytes":40120,"packets":5015,"errors":0,"dropped":0,"carrier_errors":0,
"collisions":0}}}]"""

IP_CAN0_DOWN = """[{"ifindex":3,"ifname":"can0","flags":["NOARP","ECHO"],"mtu":16,
"qdisc":"pfifo_fast","operstate":"DOWN","txqlen":10,"link_type":"can",
"linkinfo":{"info_kind":"can","info_data":{"ctrlmode":[],"state":"STOPPED",
"restart_ms":0,"bittiming_const":{"name":"mcp251x"},"clock":4000000}},
"stats64":{"rx":{"bytes":0,"packets":0,"errors":0,"dropped":0,"over_errors":0},
"tx":{"bytes":0,"packets":0,"errors":0,"dropped":0}}}]"""


def levels(findings: list[doc.Finding]) -> dict[str, str]:
    return {f.text: f.level for f in findings}


def test_parse_ip_json_can0() -> None:
    link = doc.parse_ip_link_json(IP_CAN0, "can0")
    assert link.kind == "can" and link.is_up and link.source == "ip"
    assert link.can_state == "ERROR-ACTIVE"
    assert link.bitrate == 500_000 and link.sample_point == pytest.approx(0.75)
    assert (link.berr_tx, link.berr_rx, link.restart_ms) == (0, 0, 100)
    assert link.xstats["bus_off"] == 2 and link.xstats["restarts"] == 2
    assert (link.rx_packets, link.rx_dropped, link.rx_over_errors) == (119052, 41, 7)
    assert link.parent == "spi:spi0.0" and link.txqlen == 10


def test_parse_ip_json_rejects_garbage() -> None:
    with pytest.raises(ValueError, match="not JSON"):
        doc.parse_ip_link_json("Device \"can0\" does not exist.")
    with pytest.raises(ValueError, match="no interface 'can1'"):
        doc.parse_ip_link_json(IP_CAN0, "can1")
    with pytest.raises(ValueError, match="not a list"):
        doc.parse_ip_link_json("{}")


def test_assess_healthy_link_with_history() -> None:
    found = doc.assess_link(doc.parse_ip_link_json(IP_CAN0), "can0", 500_000)
    by_level = {f.level for f in found}
    assert doc.FAIL not in by_level
    text = "\n".join(f"{f.level} {f.text}" for f in found)
    assert "ok bitrate 500000 bit/s, sample point 0.750 (matches the config)" in text
    assert "ok controller ERROR-ACTIVE, error counters tx 0 rx 0" in text
    assert "warn since the link came up: bus-off 2, error-passive 2, error-warning 3" in text
    assert "warn 7 frames lost in the controller" in text
    assert "warn 41 frames dropped on receive" in text
    assert "ok restarts 100 ms after bus-off" in text


def test_assess_bitrate_mismatch_and_bus_off() -> None:
    data: list[dict[str, Any]] = json.loads(IP_CAN0)
    data[0]["linkinfo"]["info_data"]["state"] = "BUS-OFF"
    data[0]["linkinfo"]["info_data"]["berr_counter"] = {"tx": 255, "rx": 0}
    found = doc.assess_link(doc.parse_ip_link_json(json.dumps(data)), "can0", 250_000)
    fails = [f.text for f in found if f.level == doc.FAIL]
    assert any("bitrate 500000 bit/s, but the config says 250000" in t for t in fails)
    assert any(t.startswith("controller BUS-OFF, error counters tx 255") for t in fails)
    assert doc.verdict(found)[0] == 1


def test_assess_down_link() -> None:
    found = doc.assess_link(doc.parse_ip_link_json(IP_CAN0_DOWN), "can0", 500_000)
    fails = [f.text for f in found if f.level == doc.FAIL]
    assert any(t.startswith("link down (operstate DOWN)") for t in fails)
    assert "no bitrate set" in fails
    assert any("restart-ms 0" in f.text and f.level == doc.WARN for f in found)


def test_missing_interface() -> None:
    found = doc.assess_link(None, "can0", 500_000)
    assert found[0].level == doc.FAIL and "interface can0 not found" in found[0].text


def test_sysfs_fallback(tmp_path: Path) -> None:
    base = tmp_path / "can0"
    (base / "statistics").mkdir(parents=True)
    (base / "operstate").write_text("up\n")
    (base / "flags").write_text("0x10081\n")  # UP|NOARP|LOWER_UP-ish
    (base / "type").write_text("280\n")
    (base / "tx_queue_len").write_text("10\n")
    for k, v in {"rx_packets": 50, "tx_packets": 5, "rx_dropped": 3, "rx_errors": 0,
                 "tx_errors": 0, "rx_over_errors": 0}.items():
        (base / "statistics" / k).write_text(f"{v}\n")
    link = doc.read_sysfs_link("can0", tmp_path)
    assert link is not None and link.kind == "can" and link.is_up and link.rx_dropped == 3
    assert doc.read_sysfs_link("can9", tmp_path) is None
    # query_link with a broken `ip` falls back to sysfs and says so
    fake_ip = tmp_path / "ip"
    fake_ip.write_text("#!/bin/sh\necho 'Object \"link\" is unknown' >&2\nexit 1\n")
    fake_ip.chmod(0o755)
    got, notes = doc.query_link("can0", ip=str(fake_ip), sys_net=tmp_path)
    assert got is not None and got.source == "sysfs"
    assert "reading /sys instead" in notes[0].text
    found = doc.assess_link(got, "can0", 500_000)
    assert any(f.level == doc.WARN and "without 'ip'" in f.text for f in found)


def test_rmem(tmp_path: Path) -> None:
    (tmp_path / "rmem_default").write_text("212992\n")
    assert doc.assess_rmem(tmp_path)[0].level == doc.WARN
    (tmp_path / "rmem_default").write_text("1048576\n")
    assert doc.assess_rmem(tmp_path)[0].level == doc.OK


def _frame_values(contract: Contract, name: str) -> dict[str, float]:
    m = contract.by_name[name]
    return {s.name: max(float(s.minimum or 0.0), 0.0) for s in m.signals
            if s.name not in ("CRC", "AliveCounter")}


@pytest.fixture
def channel() -> str:
    return f"doctor-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def sender(channel: str) -> Iterator[tuple[threading.Event, list[str], list[tuple[int, bytes]]]]:
    """A thread on the same virtual channel playing the autopilot (and whatever names given)."""
    names: list[str] = []
    extra: list[tuple[int, bytes]] = []
    stop = threading.Event()
    contract = Contract.load()
    bus = can.Bus(interface="virtual", channel=channel)

    def loop() -> None:
        while not stop.is_set():
            for name in names:
                arb, data = contract.encode(name, _frame_values(contract, name))
                bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
            for arb, data in extra:
                bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
            stop.wait(0.02)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    yield stop, names, extra
    stop.set()
    thread.join(5)
    bus.shutdown()


def run_doctor(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["doctor", *argv])
    return code, capsys.readouterr().out


AP = ["AP_Position", "AP_Kinematics", "AP_Attitude", "AP_Status"]


def test_live_all_telemetry(channel: str, sender: Any, capsys: pytest.CaptureFixture[str]) -> None:
    _, names, extra = sender
    names.extend([*AP, "RADIO_PeerPosition03"])
    extra.append((0x7E0, bytes(8)))
    code, out = run_doctor(["--interface", "virtual", "--channel", channel,
                            "--seconds", "0.6"], capsys)
    assert code == 0, out
    assert "virtual is not SocketCAN: link checks skipped" in out
    assert "ok    autopilot telemetry: all 4 frames seen" in out
    assert "radio: peers 3 heard" in out
    assert "ids not in the contract: 0x7E0" in out
    for name in AP:
        row = next(line for line in out.splitlines() if f" {name} " in line)
        assert int(row.split()[2]) > 0 and row.rstrip().endswith("-")  # frames, none rejected
    assert out.rstrip().endswith("verdict: OK with 1 warning")


def test_live_missing_and_corrupt(channel: str, sender: Any,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    _, names, extra = sender
    names.extend(["AP_Position", "AP_Kinematics"])
    extra.append((0x102, b"\x01\x02\x03"))  # AP_Attitude, 3 bytes instead of 8
    code, out = run_doctor(["--interface", "virtual", "--channel", channel,
                            "--seconds", "0.6"], capsys)
    assert code == 1
    assert "fail  autopilot telemetry missing: AP_Status" in out
    assert "fail  frames the supervisor would reject: AP_Attitude" in out
    row = next(line for line in out.splitlines() if " AP_Attitude " in line)
    assert "bad_length" in row
    assert "NOT READY" in out


def test_live_silence(channel: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, out = run_doctor(["--interface", "virtual", "--channel", channel,
                            "--seconds", "0.3"], capsys)
    assert code == 1 and "no frames at all in 0.3 s" in out


def test_config_used_and_broken_config_reported(tmp_path: Path, channel: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.toml"
    good.write_text(f'[aircraft]\nname = "uav1"\nid = 1\n[can]\ninterface = "virtual"\n'
                    f'channel = "{channel}"\n')
    code, out = run_doctor(["--config", str(good), "--seconds", "0.2"], capsys)
    assert f"supervisor doctor: virtual {channel}" in out and f"ok    config {good} loads" in out
    bad = tmp_path / "bad.toml"
    bad.write_text(f'[aircraft]\nname = "uav1"\nid = 99\n[can]\ninterface = "virtual"\n'
                   f'channel = "{channel}"\n')
    code, out = run_doctor(["--config", str(bad), "--seconds", "0.2"], capsys)
    assert code == 1
    assert "fail  config does not load" in out and "aircraft.id" in out
    assert f"supervisor doctor: virtual {channel}" in out  # [can] still taken from the file


def test_missing_socketcan_interface() -> None:
    out = io.StringIO()
    import argparse

    args = argparse.Namespace(config=None, interface="socketcan", channel="nosuchcan7",
                              bitrate=None, dbc=None, seconds=0.2)
    assert doc.run(args, out) == 1
    assert "interface nosuchcan7 not found" in out.getvalue()
    assert "listening" not in out.getvalue()


def test_restart_advice_follows_the_driver() -> None:
    """Issue 11: RestartSec= is recommended only to drivers that can restart from bus-off
    (the kernel refuses it on the others and networkd leaves the link down)."""
    from dataclasses import replace

    base = doc.parse_ip_link_json(IP_CAN0_DOWN)
    assert base is not None and base.restart_ms == 0

    def advice(driver: str | None) -> doc.Finding:
        found = doc.assess_link(replace(base, driver=driver), "can0", 500_000)
        return next(f for f in found if "automatic restart" in f.text)

    hat = advice("mcp251x")
    assert hat.level == doc.WARN and "79-can0-restart.network" in hat.text
    for cannot in ("gs_usb", ""):
        f = advice(cannot)
        assert f.level == doc.INFO and "cannot restart" in f.text, f
        assert "ip link set can0 down && sudo ip link set can0 up" in f.text
    unknown = advice("some_new_driver")
    assert unknown.level == doc.WARN and "only if the kernel accepts it" in unknown.text
    assert "restart-ms 100" in unknown.text
