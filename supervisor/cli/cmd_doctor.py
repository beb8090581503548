"""``supervisor doctor``: bring-up check of the CAN link, saying what it finds.

For a SocketCAN interface it looks at the link the way ``ip -details -statistics link show``
does (present, up, bitrate, controller state, error counters, drops; ``/sys/class/net`` when
``ip`` is missing), checks the socket receive buffer size, then listens for a few seconds and
counts the frames of every contract id, checking each as the supervisor would (length, CRC,
alive counter, ranges). It ends with a verdict and exits 0 when nothing failed (warnings
allowed), 1 otherwise. Nothing is sent on the bus.

The parsing and assessment functions are pure (text or numbers in, findings out) so they are
tested on canned ``ip -json`` output; only :func:`query_link` and :func:`listen` touch the
system.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from supervisor.errors import BusError, ConfigError, FrameError, SupervisorError
from supervisor.io import candrivers
from supervisor.io.bus import BusConfig, open_bus
from supervisor.io.contract import Contract

OK, INFO, WARN, FAIL = "ok", "info", "warn", "fail"

#: Receive buffer below which bursts are dropped on a Pi (deploy/sysctl.d sets 1 MiB).
RMEM_RECOMMENDED = 1_048_576
#: Transmit/receive error counter level at which a controller goes ERROR-WARNING.
BERR_WARNING = 96
#: ARPHRD_CAN, the link type of SocketCAN interfaces in /sys/class/net/<if>/type.
ARPHRD_CAN = 280


@dataclass(frozen=True, slots=True)
class Finding:
    """One line of the doctor's report."""

    level: str
    text: str


@dataclass(frozen=True, slots=True)
class LinkInfo:
    """What the system says about a network interface (``None``: not reported)."""

    name: str
    source: str  # "ip" or "sysfs"
    kind: str | None = None  # "can", "vcan", ...
    operstate: str | None = None
    flags: tuple[str, ...] = ()
    can_state: str | None = None
    bitrate: int | None = None
    sample_point: float | None = None
    restart_ms: int | None = None
    berr_tx: int | None = None
    berr_rx: int | None = None
    xstats: Mapping[str, int] = field(default_factory=dict)
    rx_packets: int | None = None
    tx_packets: int | None = None
    rx_errors: int | None = None
    tx_errors: int | None = None
    rx_dropped: int | None = None
    rx_over_errors: int | None = None
    txqlen: int | None = None
    parent: str | None = None
    driver: str | None = None  # the kernel driver (sysfs device/driver); None: none, or unknown

    @property
    def is_up(self) -> bool:
        return "UP" in self.flags or self.operstate == "UP"


def _int(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value
    if isinstance(value, str) and value.strip().lstrip("-").isdigit():
        return int(value)
    return None


def parse_ip_link_json(text: str, name: str | None = None) -> LinkInfo:
    """Parse ``ip -details -statistics -json link show <if>`` output.

    Raises ``ValueError`` when the text is not that output (or names another interface).
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"ip -json output is not JSON: {exc}") from exc
    if not isinstance(data, list) or not data or not isinstance(data[0], dict):
        raise ValueError("ip -json output is not a list of interfaces")
    entries = [d for d in data if isinstance(d, dict)]
    if name is not None:
        entries = [d for d in entries if d.get("ifname") == name]
        if not entries:
            raise ValueError(f"ip -json output has no interface {name!r}")
    link = entries[0]
    info = link.get("linkinfo") or {}
    data_ = info.get("info_data") or {}
    timing = data_.get("bittiming") or {}
    berr = data_.get("berr_counter") or {}
    xstats_raw = info.get("info_xstats") or {}
    stats = link.get("stats64") or link.get("stats") or {}
    rx, tx = stats.get("rx") or {}, stats.get("tx") or {}
    sp = timing.get("sample_point")
    try:
        sample_point = float(sp) if sp is not None else None
    except (TypeError, ValueError):
        sample_point = None
    parent = link.get("parentdev")
    if parent and link.get("parentbus"):
        parent = f"{link['parentbus']}:{parent}"
    return LinkInfo(
        name=str(link.get("ifname", name or "?")),
        source="ip",
        kind=info.get("info_kind"),
        operstate=link.get("operstate"),
        flags=tuple(str(f) for f in link.get("flags", ())),
        can_state=data_.get("state"),
        bitrate=_int(timing.get("bitrate")),
        sample_point=sample_point,
        restart_ms=_int(data_.get("restart_ms")),
        berr_tx=_int(berr.get("tx")),
        berr_rx=_int(berr.get("rx")),
        xstats={k: v for k, v in ((k, _int(v)) for k, v in xstats_raw.items()) if v is not None},
        rx_packets=_int(rx.get("packets")),
        tx_packets=_int(tx.get("packets")),
        rx_errors=_int(rx.get("errors")),
        tx_errors=_int(tx.get("errors")),
        rx_dropped=_int(rx.get("dropped")),
        rx_over_errors=_int(rx.get("over_errors")),
        txqlen=_int(link.get("txqlen")),
        parent=parent,
    )


def read_sysfs_link(name: str, sys_net: Path = Path("/sys/class/net")) -> LinkInfo | None:
    """What ``/sys/class/net/<name>`` tells (no bitrate or controller state); None if absent."""
    base = sys_net / name
    if not base.exists():
        return None

    def read(rel: str) -> str | None:
        try:
            return (base / rel).read_text().strip()
        except OSError:
            return None

    flags_raw = read("flags")
    flags: tuple[str, ...] = ()
    if flags_raw:
        try:
            value = int(flags_raw, 16)
            flags = tuple(f for bit, f in ((0x1, "UP"), (0x10000, "LOWER_UP")) if value & bit)
        except ValueError:
            pass
    link_type = _int(read("type"))
    def stat(key: str) -> int | None:
        return _int(read(f"statistics/{key}"))

    operstate = read("operstate")
    return LinkInfo(
        name=name, source="sysfs",
        kind="can" if link_type == ARPHRD_CAN else (f"type {link_type}" if link_type else None),
        operstate=operstate.upper() if operstate else None,
        flags=flags,
        txqlen=_int(read("tx_queue_len")),
        rx_packets=stat("rx_packets"), tx_packets=stat("tx_packets"),
        rx_errors=stat("rx_errors"), tx_errors=stat("tx_errors"),
        rx_dropped=stat("rx_dropped"), rx_over_errors=stat("rx_over_errors"),
    )


def query_link(name: str, *, ip: str | None = None,
               sys_net: Path = Path("/sys/class/net")) -> tuple[LinkInfo | None, list[Finding]]:
    """Ask ``ip`` about interface ``name``, falling back to sysfs; None if it does not exist."""
    notes: list[Finding] = []
    if not (sys_net / name).exists():
        return None, notes
    driver = candrivers.link_driver(name, sys_net)
    ip_cmd = ip or shutil.which("ip")
    if ip_cmd:
        try:
            out = subprocess.run(
                [ip_cmd, "-details", "-statistics", "-json", "link", "show", "dev", name],
                capture_output=True, text=True, timeout=5, check=True,
            )
            return replace(parse_ip_link_json(out.stdout, name), driver=driver), notes
        except (OSError, subprocess.SubprocessError, ValueError) as exc:
            notes.append(Finding(INFO, f"'ip -json link show {name}' failed ({exc}); "
                                       "reading /sys instead"))
    else:
        notes.append(Finding(INFO, "no 'ip' command (install iproute2); reading /sys instead"))
    link = read_sysfs_link(name, sys_net)
    return (replace(link, driver=driver) if link is not None else None), notes


def assess_link(link: LinkInfo | None, channel: str, expected_bitrate: int | None) -> list[Finding]:
    """Findings about a SocketCAN link (None: the interface does not exist)."""
    if link is None:
        return [Finding(FAIL, f"interface {channel} not found (no /sys/class/net/{channel}): "
                              "check the HAT's dtoverlay= line or the USB adapter, see "
                              "deploy/README.md")]
    out: list[Finding] = []
    kind = link.kind or "unknown kind"
    where = f", on {link.parent}" if link.parent else ""
    if link.kind not in (None, "can", "vcan"):
        out.append(Finding(FAIL, f"interface {channel} is a {kind} interface, not CAN"))
        return out
    out.append(Finding(OK, f"interface {channel} present ({kind}{where})"))
    if link.is_up:
        out.append(Finding(OK, f"link up (operstate {link.operstate or '?'})"))
    else:
        out.append(Finding(FAIL, f"link down (operstate {link.operstate or '?'}): bring it up "
                                 "with systemd-networkd (deploy/network/80-can0.network) or "
                                 f"'ip link set {channel} up type can bitrate ...'"))
    if link.kind == "vcan":
        out.append(Finding(INFO, "virtual CAN (vcan): no bitrate or controller state"))
    elif link.source == "sysfs":
        out.append(Finding(WARN, "bitrate and controller state unknown without 'ip'"))
    else:
        if link.bitrate is None:
            out.append(Finding(FAIL, "no bitrate set"))
        elif expected_bitrate is not None and link.bitrate != expected_bitrate:
            out.append(Finding(FAIL, f"bitrate {link.bitrate} bit/s, but the config says "
                                     f"{expected_bitrate}: every node must use the same"))
        else:
            sp = f", sample point {link.sample_point:.3f}" if link.sample_point else ""
            match = " (matches the config)" if expected_bitrate is not None else ""
            out.append(Finding(OK, f"bitrate {link.bitrate} bit/s{sp}{match}"))
        out.extend(_assess_controller(link))
    out.extend(_assess_counters(link))
    return out


def _assess_controller(link: LinkInfo) -> list[Finding]:
    out: list[Finding] = []
    state = link.can_state
    counters = ""
    if link.berr_tx is not None or link.berr_rx is not None:
        counters = f", error counters tx {link.berr_tx or 0} rx {link.berr_rx or 0}"
    if state == "ERROR-ACTIVE":
        level = WARN if max(link.berr_tx or 0, link.berr_rx or 0) >= BERR_WARNING else OK
        out.append(Finding(level, f"controller {state}{counters}"))
    elif state in ("ERROR-WARNING", "ERROR-PASSIVE"):
        out.append(Finding(WARN, f"controller {state}{counters}: errors on the bus (wiring, "
                                 "termination, bitrate of another node?)"))
    elif state == "BUS-OFF":
        out.append(Finding(FAIL, f"controller BUS-OFF{counters}: it has stopped sending; "
                                 "check wiring, termination (2 x 120 ohm) and bitrates"))
    elif state == "STOPPED":
        out.append(Finding(FAIL, "controller STOPPED (interface down)"))
    elif state is not None:
        out.append(Finding(WARN, f"controller state {state}{counters}"))
    out.extend(_assess_restart(link))
    return out


def _assess_restart(link: LinkInfo) -> list[Finding]:
    """Automatic restart after bus-off, as far as the link's driver allows it: recommending
    ``RestartSec=`` to a driver that cannot restart would have networkd leave the link down
    (``supervisor.io.candrivers``)."""
    if link.restart_ms is None:
        return []
    if link.restart_ms:
        return [Finding(OK, f"restarts {link.restart_ms} ms after bus-off")]
    name = link.driver or "this interface's driver (none in sysfs: slcan?)"
    able = candrivers.can_restart(link.driver)
    manual = (f"after a bus-off: 'sudo ip link set {link.name} down && sudo ip link set "
              f"{link.name} up'")
    if able is True:
        return [Finding(WARN, f"no automatic restart after bus-off (restart-ms 0), though "
                              f"{name} can: install deploy/network/79-can0-restart.network "
                              "(RestartSec=100ms for it) or add RestartSec=100ms to the "
                              "[CAN] section of the file that matches "
                              f"{link.name}")]
    if able is False:
        return [Finding(INFO, f"no automatic restart after bus-off: {name} cannot restart "
                              "by itself (the kernel refuses RestartSec=/restart-ms for it, "
                              f"and networkd would leave the link down); {manual}")]
    return [Finding(WARN, f"no automatic restart after bus-off (restart-ms 0); whether "
                          f"{name} can restart is not known here: try 'ip link set "
                          f"{link.name} down; ip link set {link.name} type can restart-ms 100'"
                          " and only if the kernel accepts it, add RestartSec=100ms for it "
                          "(a Driver= match, as in deploy/network/79-can0-restart.network)")]


def _assess_counters(link: LinkInfo) -> list[Finding]:
    out: list[Finding] = []
    x = link.xstats
    bad = {k: x[k] for k in ("bus_off", "error_passive", "error_warning", "bus_error")
           if x.get(k)}
    if bad:
        text = ", ".join(f"{k.replace('_', '-')} {v}" for k, v in bad.items())
        out.append(Finding(WARN, f"since the link came up: {text} "
                                 f"(restarts {x.get('restarts', 0)})"))
    if link.rx_packets is not None:
        out.append(Finding(INFO, f"frames since up: rx {link.rx_packets}, tx {link.tx_packets}"))
    if link.rx_over_errors:
        out.append(Finding(WARN, f"{link.rx_over_errors} frames lost in the controller (rx "
                                 "overruns): the CAN chip's buffer filled before the Pi read it"))
    if link.rx_dropped:
        out.append(Finding(WARN, f"{link.rx_dropped} frames dropped on receive: raise the socket "
                                 "buffers (deploy/sysctl.d/60-uav-supervisor-can.conf)"))
    if link.tx_errors:
        out.append(Finding(WARN, f"{link.tx_errors} transmit errors (is any other node "
                                 "acknowledging?)"))
    return out


def assess_rmem(proc_sys: Path = Path("/proc/sys/net/core")) -> list[Finding]:
    """Whether the socket receive buffer default is large enough for CAN bursts."""
    try:
        default = int((proc_sys / "rmem_default").read_text().strip())
    except (OSError, ValueError):
        return [Finding(INFO, "socket receive buffer size unknown (no /proc/sys/net/core)")]
    if default < RMEM_RECOMMENDED:
        return [Finding(WARN, f"socket receive buffer {default} bytes (net.core.rmem_default): "
                              f"bursts may be dropped; install "
                              "deploy/sysctl.d/60-uav-supervisor-can.conf (1 MiB)")]
    return [Finding(OK, f"socket receive buffer {default} bytes")]


@dataclass
class Traffic:
    """What :func:`listen` heard: per-id frame counts and rejections."""

    seconds: float
    frames: Counter[int] = field(default_factory=Counter)
    bad: dict[int, Counter[str]] = field(default_factory=dict)
    unknown: Counter[int] = field(default_factory=Counter)
    error_frames: int = 0
    total: int = 0


def listen(bus_config: BusConfig, contract: Contract, seconds: float,
           clock: Callable[[], float] = time.monotonic) -> Traffic:
    """Receive for ``seconds`` and check every frame against the contract.

    Raises ``BusError`` when the bus cannot be opened.
    """
    traffic = Traffic(seconds=seconds)
    bus = open_bus(bus_config)
    try:
        end = clock() + seconds
        while (left := end - clock()) > 0:
            msg = bus.recv(timeout=min(left, 0.2))
            if msg is None:
                continue
            traffic.total += 1
            if msg.is_error_frame:
                traffic.error_frames += 1
                continue
            arb = int(msg.arbitration_id)
            if msg.is_extended_id or arb not in contract.specs:
                traffic.unknown[arb] += 1
                continue
            traffic.frames[arb] += 1
            try:
                contract.decode(arb, msg.data, is_remote_frame=msg.is_remote_frame)
            except FrameError as exc:
                traffic.bad.setdefault(arb, Counter())[exc.kind] += 1
    finally:
        bus.shutdown()
    return traffic


def _senders(contract: Contract, frame_id: int) -> list[str]:
    return list(contract.specs[frame_id].message.senders or [])


def assess_traffic(traffic: Traffic, contract: Contract) -> tuple[list[str], list[Finding]]:
    """A per-id table and findings: autopilot telemetry must be there and check clean."""
    rows = [f"  {'id':<6} {'frame':<22} {'frames':>7} {'per s':>7}  rejected"]
    secs = max(traffic.seconds, 1e-9)
    for arb in sorted(traffic.frames):
        name = contract.specs[arb].message.name
        bad = traffic.bad.get(arb, Counter())
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(bad.items())) or "-"
        rows.append(f"  0x{arb:03X}  {name:<22} {traffic.frames[arb]:>7} "
                    f"{traffic.frames[arb] / secs:>7.1f}  {kinds}")
    for arb in sorted(traffic.unknown):
        rows.append(f"  0x{arb:03X}  {'(not in the contract)':<22} {traffic.unknown[arb]:>7} "
                    f"{traffic.unknown[arb] / secs:>7.1f}  -")
    out: list[Finding] = []
    if traffic.total == 0:
        out.append(Finding(FAIL, f"no frames at all in {traffic.seconds:g} s: is the autopilot "
                                 "powered and connected, and is the bitrate right?"))
        return rows, out
    telemetry = sorted(i for i in contract.specs if "AP" in _senders(contract, i))
    missing = [contract.specs[i].message.name for i in telemetry if not traffic.frames.get(i)]
    if missing:
        out.append(Finding(FAIL, f"autopilot telemetry missing: {', '.join(missing)}"))
    elif telemetry:
        out.append(Finding(OK, f"autopilot telemetry: all {len(telemetry)} frames seen"))
    rejected = {contract.specs[i].message.name: sum(c.values()) for i, c in traffic.bad.items()}
    if rejected:
        text = ", ".join(f"{n} {v}" for n, v in sorted(rejected.items()))
        out.append(Finding(FAIL, f"frames the supervisor would reject: {text}"))
    peers = sorted({p for i in traffic.frames if (p := contract.specs[i].peer_id) is not None})
    if peers:
        out.append(Finding(INFO, f"radio: peers {', '.join(map(str, peers))} heard"))
    else:
        out.append(Finding(INFO, "radio: no peer frames (fine for a leader, or with the "
                                 "radio off)"))
    sup = [contract.specs[i].message.name for i in traffic.frames
           if "SUP" in _senders(contract, i)]
    if sup:
        out.append(Finding(WARN, f"a supervisor is already sending ({', '.join(sorted(sup))}): "
                                 "is the service running?"))
    if traffic.unknown:
        unknown = ", ".join(f"0x{i:X}" for i in sorted(traffic.unknown))
        out.append(Finding(WARN, f"ids not in the contract: {unknown} (another device on the "
                                 "bus, or a DBC mismatch)"))
    if traffic.error_frames:
        out.append(Finding(WARN, f"{traffic.error_frames} CAN error frames"))
    return rows, out


def verdict(findings: Iterable[Finding]) -> tuple[int, str]:
    """Exit code and closing line: 1 if anything failed."""
    levels = Counter(f.level for f in findings)
    if levels[FAIL]:
        return 1, (f"verdict: NOT READY ({levels[FAIL]} failed, "
                   f"{levels[WARN]} warning{'s' if levels[WARN] != 1 else ''})")
    if levels[WARN]:
        return 0, f"verdict: OK with {levels[WARN]} warning{'s' if levels[WARN] > 1 else ''}"
    return 0, "verdict: OK"


def _print(f: Finding, out: TextIO) -> None:
    print(f"  {f.level:<5} {f.text}", file=out)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "doctor", help="check the CAN link and the autopilot's traffic (bring-up)",
        description="Check the CAN interface (present, up, bitrate, controller state, error "
                    "counters, drops), the socket buffer size, then listen and count the "
                    "frames of every contract id, checking them as the supervisor would. "
                    "Sends nothing. Exit 0 when nothing failed (warnings allowed), 1 otherwise.")
    p.add_argument("--config", "-c", help="supervisor.toml to take the [can] settings from")
    p.add_argument("--interface", help="python-can interface (default: config, or socketcan)")
    p.add_argument("--channel", help="channel, e.g. can0 (default: config, or can0)")
    p.add_argument("--bitrate", type=int, help="expected bitrate (default: config, or 500000)")
    p.add_argument("--dbc", help="the CAN contract (default: config, or the shipped DBC)")
    p.add_argument("--seconds", type=float, default=3.0, help="how long to listen (default 3)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, out: TextIO | None = None) -> int:
    stream = out if out is not None else sys.stdout
    findings: list[Finding] = []
    if not 0 < args.seconds <= 600:
        raise ConfigError(f"--seconds {args.seconds:g} must be in (0, 600]")
    bus = BusConfig()
    dbc: str | Path | None = args.dbc
    if args.config:
        from supervisor.config import load_config

        try:
            cfg = load_config(args.config)
            bus = cfg.can
            dbc = dbc or cfg.dbc
            findings.append(Finding(OK, f"config {args.config} loads"))
        except ConfigError as exc:
            first = str(exc).splitlines()[0]
            findings.append(Finding(FAIL, f"config does not load ({first}); using the command "
                                          "line and defaults for the bus"))
            bus = _can_section_leniently(Path(args.config), bus)
    bus = replace(bus, interface=args.interface or bus.interface,
                  channel=args.channel or bus.channel, bitrate=args.bitrate or bus.bitrate)
    print(f"supervisor doctor: {bus.interface} {bus.channel}", file=stream)
    for f in findings:
        _print(f, stream)
    try:
        contract = Contract.load(dbc)
    except SupervisorError as exc:
        findings.append(Finding(FAIL, f"contract: {exc}"))
        _print(findings[-1], stream)
        code, line = verdict(findings)
        print(line, file=stream)
        return code

    def add(new: Iterable[Finding]) -> None:
        for f in new:
            findings.append(f)
            _print(f, stream)

    link_ok = True
    if bus.interface == "socketcan":
        link, notes = query_link(bus.channel)
        add(notes)
        link_findings = assess_link(link, bus.channel, bus.bitrate)
        add(link_findings)
        add(assess_rmem())
        link_ok = link is not None and link.is_up
    else:
        add([Finding(INFO, f"{bus.interface} is not SocketCAN: link checks skipped")])
    if link_ok:
        print(f"  listening {args.seconds:g} s on {bus.channel} ...", file=stream, flush=True)
        try:
            traffic = listen(bus, contract, args.seconds)
        except BusError as exc:
            add([Finding(FAIL, str(exc))])
        else:
            rows, traffic_findings = assess_traffic(traffic, contract)
            for row in rows:
                print(row, file=stream)
            add(traffic_findings)
    code, line = verdict(findings)
    print(line, file=stream)
    return code


def _can_section_leniently(path: Path, default: BusConfig) -> BusConfig:
    """The [can] table of a config that does not validate, as far as it is usable."""
    import tomllib

    try:
        can = tomllib.loads(path.read_text(encoding="utf-8")).get("can", {})
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return default
    if not isinstance(can, dict):
        return default
    interface = can.get("interface")
    channel = can.get("channel")
    bitrate = can.get("bitrate")
    return replace(
        default,
        interface=interface if isinstance(interface, str) and interface else default.interface,
        channel=channel if isinstance(channel, str) and channel else default.channel,
        bitrate=bitrate if isinstance(bitrate, int) and not isinstance(bitrate, bool)
        else default.bitrate,
    )
