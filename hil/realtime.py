"""The bench's second mode: multi-process, real time, on SocketCAN.

Each aircraft's supervisor is a real ``supervisor run --config FILE`` process on its own
SocketCAN bus (``vcan0``, ``vcan1``, ...), exactly as it runs on a Raspberry Pi; the bench
process plays everything else (the aircraft, their autopilot nodes, the radio link) on the
same buses, paced by the wall clock at the control step. Nothing is lock-step any more: the
supervisors tick on their own clocks, frames cross process boundaries through the kernel, a
slow step is late rather than waited for. So this mode proves what the in-process bench
cannot (the service, its config, the kernel filters, the timing) and is how the bench will
run against real boards, whose buses are ``can0``... instead of ``vcan0``...

What is recorded is what the in-process bench records (``Sample``, ``BenchResult``), so
``hil.metrics`` computes the same metrics.json; the supervisors' mode and module come from
their ``SUP_Status`` heartbeats on the bus, since their objects live in other processes.
Timing (late steps, skipped steps) and process health (crashes, kills, restarts) are
reported on top, in ``RealtimeStats``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import can

from hil.bench import (
    CONTROL_DT,
    BenchResult,
    Sample,
    apply_gps_noise,
    apply_radio_faults,
    apply_wind,
    build_formation,
    close_all,
    leg_turn_limits,
    make_aircraft,
    make_autopilot,
    make_plan,
    slot_error,
    start_state,
)
from hil.groundlink import check_gcs_url, gcs_section, load_gcs_key
from hil.nodes import AutopilotNode, RadioLink
from hil.preflight import check_flyable
from hil.runconfig import to_toml
from hil.scenario import Scenario
from hil.weather import WindField
from supervisor.app import NO_LEADER
from supervisor.config import load_config
from supervisor.errors import BusError, ConfigError, ScenarioError, SupervisorError
from supervisor.formation.geometry import SlotGeometry
from supervisor.formation.spec import FormationSpec
from supervisor.geodesy import LocalFrame
from supervisor.io.bus import BusConfig
from supervisor.io.codes import shipped_codes
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.model import AircraftLimits, Mode, Module

#: A supervisor whose heartbeat (2 Hz) is older than this is taken as not running.
STATUS_STALE_S = 1.5
#: How long ``shutdown()`` waits after SIGTERM before it sends SIGKILL.
TERM_TIMEOUT_S = 5.0
_MODE_NAMES = shipped_codes().mode_names
_MODULE_NAMES = shipped_codes().module_names
_LOOP_LINE = re.compile(r"stopped after (\d+) ticks \((\d+) overruns, max tick ([\d.]+) ms\)")


class RealtimeSetupError(SupervisorError, RuntimeError):
    """The real-time bench could not start: a supervisor process exited or never came up."""


# -- the run directory ----------------------------------------------------------------------

def channels_for(count: int, prefix: str = "vcan", offset: int = 0) -> list[str]:
    """The bus of each aircraft, in formation order: ``prefix+offset`` onwards."""
    return [f"{prefix}{offset + k}" for k in range(count)]


def missing_interfaces(channels: Sequence[str], sys_net: Path = Path("/sys/class/net")
                       ) -> list[str]:
    """The channels that are not network interfaces here (SocketCAN buses are)."""
    return [ch for ch in channels if not (sys_net / ch).exists()]


def require_interfaces(channels: Sequence[str], sys_net: Path = Path("/sys/class/net")) -> None:
    """Raise ``BusError`` (one line, saying how to fix it) unless every channel exists."""
    missing = missing_interfaces(channels, sys_net)
    if not missing:
        if not hasattr(socket, "AF_CAN"):
            raise BusError("this Python has no SocketCAN support (socket.AF_CAN); the "
                           "real-time bench needs Linux")
        return
    first = missing[0]
    raise BusError(
        f"SocketCAN interface{'s' if len(missing) > 1 else ''} {', '.join(missing)} missing: "
        f"create {'them' if len(missing) > 1 else 'it'} (sudo modprobe vcan; sudo ip link add "
        f"dev {first} type vcan; sudo ip link set up {first}; one per aircraft) or run under "
        f"tools/uml/run-in-uml.sh -- hil-bench fly ... --mode realtime")


def _toml_str(s: str) -> str:
    # a JSON string literal is a valid TOML basic string (same escapes, \uXXXX included)
    return json.dumps(s)


def supervisor_toml(sc: Scenario, name: str, aircraft_id: int, channel: str, algorithm: str,
                    formation_file: str, gcs: Mapping[str, Any] | None = None) -> str:
    """The ``supervisor run`` config of one bench aircraft: the settings of the in-process
    bench's ``supervisor_config`` (home, rates, algorithm) on a SocketCAN bus, with the
    formation read from ``formation_file`` (relative to the config file), and ``gcs`` as its
    ``[gcs]`` section when the bench has a ground link (``hil.groundlink.gcs_section``)."""
    extra = to_toml({"gcs": gcs}) if gcs else ""
    return "\n".join([
        f"# written by hil-bench (real-time mode) for scenario {sc.name}",
        "[aircraft]",
        f"name = {_toml_str(name)}",
        f"id = {aircraft_id}",
        f"home = [{sc.lat!r}, {sc.lon!r}, {sc.alt!r}]",
        "",
        "[can]",
        'interface = "socketcan"',
        f"channel = {_toml_str(channel)}",
        "",
        "[formation]",
        f"file = {_toml_str(formation_file)}",
        f"drone = {_toml_str(name)}",
        f"algorithm = {_toml_str(algorithm)}",
        "",
        "[loop]",
        f"rate_hz = {1.0 / CONTROL_DT!r}",
        "heartbeat_hz = 2.0",
        f"own_state_hz = {sc.radio_hz!r}",
        "",
    ]) + extra


def write_run_dir(sc: Scenario, formation: FormationSpec, run_dir: Path,
                  channels: dict[int, str], algorithm: str, *, gcs: str | None = None,
                  gcs_key: Path | None = None) -> dict[int, Path]:
    """Write ``formation.json`` and one ``supervisor-NAME.toml`` per aircraft into
    ``run_dir``; each config is read back with the supervisor's own loader, so a config the
    service would refuse fails here, with its message. With a ground-link URL ``gcs`` each
    config has a ``[gcs]`` section to it (its own system id, the key file ``gcs_key``): each
    supervisor process opens its own link. Returns the config of each aircraft."""
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "formation.json").write_text(formation.to_json(), encoding="utf-8")
    out: dict[int, Path] = {}
    for d in formation.drones:
        path = run_dir / f"supervisor-{d.name}.toml"
        section = None if gcs is None else gcs_section(gcs, d.aircraft_id, gcs_key)
        path.write_text(supervisor_toml(sc, d.name, d.aircraft_id, channels[d.aircraft_id],
                                        algorithm, "formation.json", section),
                        encoding="utf-8")
        load_config(path)
        out[d.aircraft_id] = path
    return out


# -- the supervisor processes ---------------------------------------------------------------

def supervisor_command(config: Path) -> list[str]:
    """``supervisor run`` for ``config``, with this interpreter (the venv the bench runs in)."""
    return [sys.executable, "-m", "supervisor.cli.main", "run", "--config", str(config),
            "--log-level", "info"]


def _child_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")}
    env["PYTHONUNBUFFERED"] = "1"  # a killed process's last lines are in its log
    return env


@dataclass
class ProcessEvent:
    """Something that happened to a supervisor process, at bench time ``t``."""

    t: float
    kind: str  # "crash" (exited by itself), "killed" (fault), "restarted"
    returncode: int | None = None
    last_line: str = ""


class SupervisorProcess:
    """One aircraft's supervisor as a child process, its output in ``log_dir``.

    ``command`` builds the argument list from the config path (tests pass a fake child).
    Each start gets its own log file (``supervisor-NAME.log``, then ``...-restart1.log``).
    A process that exits without being asked to is a crash: ``check()`` reports it once.
    """

    def __init__(self, name: str, config: Path, log_dir: Path, *,
                 command: Callable[[Path], list[str]] = supervisor_command) -> None:
        self.name = name
        self.config = config
        self.log_dir = log_dir
        self.command = command
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self.logs: list[Path] = []
        self.events: list[ProcessEvent] = []
        self.expected_exit = False
        self._reported = False

    @property
    def log(self) -> Path | None:
        """The log file of the current (or last) start."""
        return self.logs[-1] if self.logs else None

    def start(self) -> None:
        """Spawn the process (again, after a kill)."""
        if self.running:
            raise RuntimeError(f"supervisor {self.name} is already running")
        suffix = "" if self.starts == 0 else f"-restart{self.starts}"
        log = self.log_dir / f"supervisor-{self.name}{suffix}.log"
        with log.open("wb") as out:
            self.proc = subprocess.Popen(self.command(self.config), stdin=subprocess.DEVNULL,
                                         stdout=out, stderr=subprocess.STDOUT,
                                         env=_child_env(), close_fds=True,
                                         preexec_fn=_die_with_parent)
        self.logs.append(log)
        self.starts += 1
        self.expected_exit = False
        self._reported = False

    @property
    def running(self) -> bool:
        """True while the process exists and has not exited."""
        return self.proc is not None and self.proc.poll() is None

    @property
    def pid(self) -> int | None:
        """The current process id (None before the first start)."""
        return self.proc.pid if self.proc is not None else None

    def check(self, t: float) -> ProcessEvent | None:
        """A ``crash`` event the first time the process is found exited unasked."""
        if self.proc is None or self._reported or self.expected_exit:
            return None
        rc = self.proc.poll()
        if rc is None:
            return None
        self._reported = True
        ev = ProcessEvent(t, "crash", rc, self.last_line())
        self.events.append(ev)
        return ev

    def kill(self, t: float) -> None:
        """SIGKILL, as a crashing computer would stop it (no release frame); a fault."""
        if self.proc is None or not self.running:
            return
        self.expected_exit = True
        self.proc.kill()
        self.proc.wait()
        self.events.append(ProcessEvent(t, "killed", self.proc.returncode))

    def restart(self, t: float) -> None:
        """Start a killed process again."""
        self.start()
        self.events.append(ProcessEvent(t, "restarted"))

    def terminate(self) -> None:
        """Ask the process to stop (SIGTERM); see ``wait_or_kill``."""
        if self.proc is not None and self.running:
            self.expected_exit = True
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)

    def wait_or_kill(self, timeout: float) -> int | None:
        """Wait up to ``timeout`` s for the process to exit, then SIGKILL it."""
        if self.proc is None:
            return None
        try:
            return self.proc.wait(timeout=max(timeout, 0.0))
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()

    def last_line(self) -> str:
        """The last non-empty line of the current log (why it died, usually)."""
        if self.log is None or not self.log.exists():
            return ""
        lines = [x for x in self.log.read_text(errors="replace").splitlines() if x.strip()]
        return lines[-1].strip() if lines else ""

    def loop_stats(self) -> dict[str, float] | None:
        """The service's own timing, from its last log line ``stopped after N ticks (M
        overruns, max tick X ms)``; None if it did not stop cleanly."""
        if self.log is None or not self.log.exists():
            return None
        found = _LOOP_LINE.findall(self.log.read_text(errors="replace"))
        if not found:
            return None
        ticks, overruns, max_ms = found[-1]
        return {"ticks": int(ticks), "overruns": int(overruns), "max_tick_ms": float(max_ms)}


def stop_all(procs: Sequence[SupervisorProcess], timeout: float = TERM_TIMEOUT_S) -> None:
    """SIGTERM every process, then give them ``timeout`` s together before SIGKILL."""
    for p in procs:
        p.terminate()
    deadline = time.monotonic() + timeout
    for p in procs:
        p.wait_or_kill(deadline - time.monotonic())


# -- pacing ---------------------------------------------------------------------------------

class Pacer:
    """Runs step ``k`` at ``t0 + k * dt`` of the wall clock.

    A step that ends after the next one's start time is an overrun; if the bench falls a
    whole step or more behind, the steps it missed are skipped (the aircraft then fly the
    longer interval in one go), so the bench stays in real time rather than drifting. Clock
    and sleep are injectable for tests.
    """

    def __init__(self, dt: float, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        self.dt = dt
        self.clock = clock
        self.sleep = sleep
        self.t0 = 0.0
        self.overruns = 0
        self.skipped = 0
        self.max_late_s = 0.0

    def start(self) -> None:
        """Time zero of the run is now."""
        self.t0 = self.clock()

    def elapsed(self) -> float:
        """Wall seconds since ``start()``."""
        return self.clock() - self.t0

    def wait_for(self, k: int) -> None:
        """Sleep until step ``k`` is due (no sleep if it already is)."""
        left = self.t0 + k * self.dt - self.clock()
        if left > 0:
            self.sleep(left)
        else:
            self.max_late_s = max(self.max_late_s, -left)

    def next_step(self, k: int) -> int:
        """After step ``k`` is done: the step to run next (``k + 1``, or later if behind)."""
        behind = self.elapsed() - (k + 1) * self.dt
        if behind <= 0:
            return k + 1
        self.overruns += 1
        nxt = max(k + 1, math.floor(self.elapsed() / self.dt + 1e-9))
        self.skipped += nxt - (k + 1)
        return nxt


# -- the bench ------------------------------------------------------------------------------

@dataclass
class RealtimeStats:
    """How the real-time run kept time and how its processes fared."""

    channels: dict[str, str] = field(default_factory=dict)  # aircraft name -> bus
    steps: int = 0
    overruns: int = 0
    skipped_steps: int = 0
    max_step_s: float = 0.0
    max_late_s: float = 0.0
    startup_s: float = 0.0
    status_frames: dict[str, int] = field(default_factory=dict)
    in_control_percent: dict[str, float] = field(default_factory=dict)
    supervisor_alive_percent: dict[str, float] = field(default_factory=dict)
    crashes: int = 0
    kills: int = 0
    restarts: int = 0
    events: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    supervisor_loop: dict[str, dict[str, float] | None] = field(default_factory=dict)
    bench_io: dict[str, dict[str, int]] = field(default_factory=dict)
    logs: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (for metrics.json's ``realtime`` section)."""
        return asdict(self)


@dataclass
class RealtimeResult(BenchResult):
    """A ``BenchResult`` (same metrics) plus the real-time report."""

    realtime: RealtimeStats = field(default_factory=RealtimeStats)


def realtime_metrics(res: BenchResult) -> dict[str, Any]:
    """``hil.metrics.compute_metrics`` of the run, with ``realtime`` added if it has one."""
    from hil.metrics import compute_metrics

    m = compute_metrics(res)
    if isinstance(res, RealtimeResult):
        m["mode"] = "realtime"
        m["realtime"] = res.realtime.to_dict()
    return m


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM it when the bench process dies (Linux
    ``PR_SET_PDEATHSIG``), so a bench killed with SIGKILL leaves no supervisor running on
    the buses. Best effort: without prctl the bench's own shutdown still stops them."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG


class RealtimeBench:
    """One scenario flown in real time, each supervisor a ``supervisor run`` process.

    Aircraft ``k`` of the formation (in formation order) is on bus ``channel_prefix +
    str(channel_offset + k)``. ``run_dir`` receives the configs, the formation file, one log
    per supervisor process and (``log_can``) one candump-format log per bus. ``command``
    builds a supervisor's argument list from its config path. The processes start in
    ``__init__``; construction returns once every supervisor has sent its first heartbeat
    (or raises ``RealtimeSetupError`` naming the one that did not, with its last log line).

    Faults are the scenario's, as the in-process bench injects them, except
    ``kill_supervisor``: here the process really is SIGKILLed at ``at_s`` (no release frame,
    as a computer that dies) and, if ``until_s`` is finite and ``restart_killed``, started
    again at ``until_s`` (its start-up time is part of the outage). A process that exits
    unasked is a crash: counted, its exit status and last log line kept, and the flight goes
    on without it (its autopilot falls back after the command timeout).

    ``gcs``: a ground-link URL (``udpout:127.0.0.1:14550``) written into each supervisor's
    config as its ``[gcs]`` section, so each process streams to it as its own MAVLink system
    (``aircraft id + 1``) and takes its commands, signed with ``gcs_key`` if given
    (``hil.groundlink``: a URL several processes cannot share is refused first).
    """

    def __init__(self, scenario: Scenario, run_dir: Path, *, algorithm: str | None = None,
                 channel_prefix: str = "vcan", channel_offset: int = 0, log_can: bool = True,
                 command: Callable[[Path], list[str]] = supervisor_command,
                 startup_timeout_s: float = 90.0, term_timeout_s: float = TERM_TIMEOUT_S,
                 restart_killed: bool = True, gcs: str | None = None,
                 gcs_key: Path | None = None) -> None:
        self.sc = scenario
        self.algorithm = algorithm or scenario.algorithm
        self.run_dir = Path(run_dir)
        self.term_timeout_s = term_timeout_s
        self.restart_killed = restart_killed
        self.log_can = log_can
        if scenario.virtual_leader:
            raise ScenarioError(f"{scenario.source}: formation.virtual_leader: the real-time "
                                "bench does not fly a virtual leader yet (fly it in-process)")
        self.formation = build_formation(scenario)
        lead = self.formation.leader()
        if lead is None:
            raise ValueError("the bench needs a formation with a leader")
        if gcs is not None:  # refused before a process starts, not by each of them
            check_gcs_url(gcs, len(self.formation.drones))
            if gcs_key is not None:
                load_gcs_key(gcs_key)
        elif gcs_key is not None:
            raise ConfigError("a signing key needs a ground link (--gcs URL)", "--gcs-key")
        self.gcs, self.gcs_key = gcs, gcs_key
        self.leader_id = lead.aircraft_id
        self.names = {d.aircraft_id: d.name for d in self.formation.drones}
        ids = [d.aircraft_id for d in self.formation.drones]
        chans = channels_for(len(ids), channel_prefix, channel_offset)
        self.channels = dict(zip(ids, chans, strict=True))
        self.frame = LocalFrame(scenario.lat, scenario.lon, scenario.alt)
        self.stats = RealtimeStats(channels={self.names[i]: c for i, c in self.channels.items()})
        self._closers: list[Callable[[], None]] = []
        self.procs: dict[int, SupervisorProcess] = {}
        self.aircraft: dict[int, Any] = {}
        self.autopilots: dict[int, AutopilotNode] = {}
        self.io: dict[int, IOManager] = {}
        self.recorders: dict[int, tuple[can.BusABC, can.CanutilsLogWriter]] = {}
        self._formations: dict[int, FormationSpec] = {self.leader_id: self.formation}
        self._status_leader: dict[int, int] = {}
        self._t0 = time.monotonic()
        self._closed = False
        require_interfaces(chans)
        try:
            configs = write_run_dir(scenario, self.formation, self.run_dir, self.channels,
                                    self.algorithm, gcs=gcs, gcs_key=gcs_key)
            self._build_aircraft()
            for i, path in configs.items():
                self.procs[i] = SupervisorProcess(self.names[i], path, self.run_dir,
                                                  command=command)
            self._closers.append(self._stop_processes)
            for p in self.procs.values():
                p.start()
            self._wait_for_heartbeats(startup_timeout_s)
        except BaseException:
            self.shutdown()
            raise

    # -- set-up ---------------------------------------------------------------------------
    def clock(self) -> float:
        """Real seconds since the run started (receive stamps of the bench's buses)."""
        return time.monotonic() - self._t0

    def _build_aircraft(self) -> None:
        sc = self.sc
        limits = AircraftLimits()
        check_flyable(sc, limits)
        self.wind = WindField(sc)
        rates = leg_turn_limits(sc, self.formation, limits)
        for d in self.formation.drones:
            i = d.aircraft_id
            state = start_state(sc, self.formation, i)
            geo = self.frame.to_geo(state)
            ac = make_aircraft(sc, self.frame, state, i, limits)
            self._closers.append(ac.shutdown)
            self.aircraft[i] = ac
            channel = self.channels[i]
            # one socket per bus for the autopilot, the radio and the heartbeat monitor
            io = IOManager(Contract.load(), BusConfig("socketcan", channel), clock=self.clock,
                           threaded=False)
            self._closers.append(io.shutdown)
            if not io.start():
                raise BusError(f"cannot open {channel}: {io.health.last_error}")
            self.io[i] = io
            self.autopilots[i] = make_autopilot(sc, ac, io, i,
                                                make_plan(sc, self.formation, limits,
                                                          geo.alt_m, rates))
        if self.log_can:
            for i, channel in self.channels.items():
                rec = can.Bus(interface="socketcan", channel=channel)
                self._closers.append(rec.shutdown)
                writer = can.CanutilsLogWriter(self.run_dir / f"can-{self.names[i]}.log",
                                               channel=channel)
                self._closers.append(writer.stop)
                self.recorders[i] = (rec, writer)
        self.radio = RadioLink(self.io, latency_s=sc.latency_s, jitter_s=sc.jitter_s,
                               loss=sc.loss, range_m=sc.range_m, seed=sc.seed)
        apply_radio_faults(self.radio, sc, self.leader_id)

    def _wait_for_heartbeats(self, timeout: float) -> None:
        t0 = time.monotonic()
        waiting = set(self.procs)
        while waiting:
            for i in sorted(waiting):
                io = self.io[i]
                io.poll()
                st = io.latest("SUP_Status")
                if st is not None and int(st.values["AircraftId"]) == i:
                    waiting.discard(i)
                    continue
                p = self.procs[i]
                if not p.running:
                    rc = p.proc.returncode if p.proc is not None else None
                    raise RealtimeSetupError(
                        f"supervisor {p.name} ({self.channels[i]}) exited with status {rc} "
                        f"before its first heartbeat: {p.last_line() or 'no output'} "
                        f"(log {p.log})")
            self._drain_recorders()
            if not waiting:
                break
            if time.monotonic() - t0 > timeout:
                names = ", ".join(self.names[i] for i in sorted(waiting))
                raise RealtimeSetupError(f"no heartbeat from supervisor(s) {names} within "
                                         f"{timeout:g} s (logs in {self.run_dir})")
            time.sleep(0.05)
        self.stats.startup_s = time.monotonic() - t0

    # -- the run --------------------------------------------------------------------------
    def _faults_at(self, t: float) -> None:
        apply_gps_noise(self.autopilots, self.sc, t)
        for f in self.sc.faults:
            if f.kind == "kill_supervisor" and f.aircraft in self.procs:
                p = self.procs[f.aircraft]
                if f.at_s <= t < f.until_s and p.running and not p.expected_exit:
                    p.kill(t)
                    self.stats.kills += 1
                elif (t >= f.until_s and self.restart_killed and p.expected_exit
                      and not p.running and p.events and p.events[-1].kind == "killed"
                      and p.events[-1].t < f.until_s):
                    p.restart(t)
                    self.stats.restarts += 1

    def _check_processes(self, t: float) -> None:
        for p in self.procs.values():
            if p.check(t) is not None:
                self.stats.crashes += 1

    def run(self, progress: Callable[[float], None] | None = None) -> RealtimeResult:
        """Fly the scenario to its end in real time; returns the recorded samples."""
        samples: list[Sample] = []
        steps = round(self.sc.duration_s / CONTROL_DT)
        in_control = dict.fromkeys(self.aircraft, 0)
        alive = dict.fromkeys(self.aircraft, 0)
        pacer = Pacer(CONTROL_DT)
        self._t0 = time.monotonic()
        pacer.t0 = self._t0
        wall0 = time.perf_counter()
        k, prev, done = 0, 0, 0
        last_pos: dict[int, tuple[float, float, float]] = {}
        next_progress = 0
        while k <= steps:
            pacer.wait_for(k)
            w0 = time.monotonic()
            t = k * CONTROL_DT
            self._faults_at(t)
            if k > prev:
                apply_wind(self.aircraft, self.wind, prev * CONTROL_DT, last_pos)
                for ac in self.aircraft.values():
                    ac.run_for((k - prev) * CONTROL_DT)
            prev = k
            truth = {i: ac.state() for i, ac in self.aircraft.items()}
            pos = {i: self._enu(s) for i, s in truth.items()}
            last_pos = pos
            for ap in self.autopilots.values():
                ap.send_telemetry(t)
            self.radio.step(t, pos)  # polls every bus
            for i, ap in self.autopilots.items():
                ap.apply_commands(t)
                in_control[i] += ap.in_control
            self._check_processes(t)
            alive_now = self._record(t, truth, pos, samples)
            for i in alive_now:
                alive[i] += 1
            self._drain_recorders()
            done += 1
            self.stats.max_step_s = max(self.stats.max_step_s, time.monotonic() - w0)
            if progress is not None and k >= next_progress:
                progress(k / steps)
                next_progress = k + 50
            if k == steps:
                break
            k = min(pacer.next_step(k), steps)
        if progress is not None:
            progress(1.0)
        wall = time.perf_counter() - wall0
        st = self.stats
        st.steps, st.overruns, st.skipped_steps = done, pacer.overruns, pacer.skipped
        st.max_late_s = pacer.max_late_s
        for i, name in self.names.items():
            st.in_control_percent[name] = round(100.0 * in_control[i] / max(done, 1), 2)
            st.supervisor_alive_percent[name] = round(100.0 * alive[i] / max(done, 1), 2)
            rec = self.io[i].latest("SUP_Status")
            st.status_frames[name] = rec.seq if rec is not None else 0
            st.bench_io[name] = {k2: v for k2, v in self.io[i].counters.items() if v}
        self._stop_processes()
        return RealtimeResult(
            self.sc, self.algorithm, samples, self.names, self.leader_id, wall,
            dict(self.radio.stats),
            [self.run_dir / f"can-{self.names[i]}.log" for i in self.recorders],
            {i: self._sup_counters(i) for i in self.names}, realtime=st)

    def _sup_counters(self, i: int) -> dict[str, int]:
        rec = self.io[i].latest("SUP_Counters")
        if rec is None:
            return {}
        v = rec.values
        return {"rx_bad_frames": int(v["RxBadFrames"]), "tx_failures": int(v["TxFailures"]),
                "bus_restarts": int(v["BusRestarts"]), "rule_faults": int(v["RuleFaults"]),
                "intent_distrusts": int(v["IntentDistrusts"])}

    def _enu(self, s: Any) -> tuple[float, float, float]:
        e, n, u = self.frame.to_enu(s.lat_deg, s.lon_deg, s.alt_m)
        return float(e), float(n), float(u)

    def _slot(self, i: int, leader_id: int) -> SlotGeometry | None:
        f = self._formations.get(leader_id)
        if f is None:
            try:
                f = self.formation.with_leader(self.names[leader_id])
            except SupervisorError:
                return None
            self._formations[leader_id] = f
        try:
            return f.slot_geometry(self.names[i])
        except Exception:
            return None

    def _record(self, t: float, truth: dict[int, Any], pos: dict[int, tuple[float, float, float]],
                out: list[Sample]) -> list[int]:
        """Append one sample per aircraft; returns the aircraft whose supervisor is alive
        (heartbeat fresh)."""
        now = self.clock()
        alive = []
        for i, s in truth.items():
            st = self.io[i].latest("SUP_Status")
            mode, module = Mode.UNATTENDED.value, Module.NONE.value
            # a stamp "in the future" is from before run() restarted the clock
            if st is not None and 0.0 <= now - st.t <= STATUS_STALE_S and \
                    int(st.values["AircraftId"]) == i:
                alive.append(i)
                mode = _MODE_NAMES.get(int(st.values["FormationMode"]), mode)
                module = _MODULE_NAMES.get(int(st.values["ActiveModule"]), module)
                lead = int(st.values["LeaderId"])
                if lead != NO_LEADER and lead in self.names:
                    self._status_leader[i] = lead
            smp = Sample(t, i, *pos[i], s.course, s.ground_speed, mode, module)
            lead_id = self._status_leader.get(i, self.leader_id)
            if i in alive:
                smp.leader_id = lead_id
                smp.role = "leader" if lead_id == i else "follower"
            if lead_id != i and lead_id in truth:
                g = self._slot(i, lead_id)
                if g is not None:
                    smp.err_along, smp.err_cross, smp.err_up = slot_error(
                        pos[i], pos[lead_id], truth[lead_id].course, g.along, g.cross, g.up)
            out.append(smp)
        return alive

    def _drain_recorders(self) -> None:
        for rec, writer in self.recorders.values():
            while (msg := rec.recv(0.0)) is not None:
                writer.on_message_received(msg)

    # -- shutdown -------------------------------------------------------------------------
    def _stop_processes(self) -> None:
        procs = list(self.procs.values())
        if not procs or all(p.proc is None for p in procs):
            return
        stop_all(procs, self.term_timeout_s)
        st = self.stats
        for i, p in self.procs.items():
            name = self.names[i]
            if p.proc is not None:
                st.exit_codes[name] = p.proc.returncode
            st.supervisor_loop[name] = p.loop_stats()
            st.events[name] = [asdict(e) for e in p.events]
            st.logs = sorted({*st.logs, *(str(x) for x in p.logs)})

    def shutdown(self) -> None:
        """Stop every supervisor process (SIGTERM, then SIGKILL after ``term_timeout_s``),
        close every bus, log and simulator. Idempotent."""
        if self._closed:
            return
        self._closed = True
        close_all(self._closers)

    def __enter__(self) -> RealtimeBench:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
