"""Issue 12: stock MAVProxy (PyPI ``MAVProxy``, the ``dev`` extra) against a short bench flight.

MAVProxy runs as its own process on ``udpin``; the bench streams its three aircraft to it
(``hil-bench fly --gcs``). Commands go in on MAVProxy's standard input once it has detected
the aircraft: a ``--cmd`` runs at start-up, before a ``udpin`` link has heard anyone, so
there would be no address to send it to. MAVProxy is otherwise unchanged: its own ``long``,
``mode`` and ``wp load``/``wp list`` commands, its own vehicle detection.
"""

from __future__ import annotations

import importlib.util
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from supervisor.model import Module

if importlib.util.find_spec("MAVProxy") is None:  # pragma: no cover - the dev extra has it
    if os.environ.get("CI"):
        raise RuntimeError("MAVProxy is not installed (pip install -e '.[dev]')")
    pytest.skip("MAVProxy is not installed (pip install -e '.[dev]')", allow_module_level=True)


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return int(port)


class MavProxy:
    """``mavproxy.py --master udpin:...`` as a child process, read without blocking."""

    def __init__(self, port: int, home: Path) -> None:
        env = dict(os.environ, MAVLINK20="1", HOME=str(home))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{port}",
             "--source-system=255", f"--state-basedir={home}", "--nowait",
             "--default-modules=cmdlong,mode"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
            cwd=home)
        assert self.proc.stdout is not None
        os.set_blocking(self.proc.stdout.fileno(), False)
        self.out = ""

    def read(self) -> str:
        assert self.proc.stdout is not None
        try:
            chunk = os.read(self.proc.stdout.fileno(), 65536)
        except BlockingIOError:
            chunk = b""
        self.out += chunk.decode("utf-8", "replace")
        return self.out

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line.encode() + b"\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        # its "exit" command and SIGTERM wait seconds for its threads; it keeps nothing
        # but a telemetry log in the test's directory
        self.proc.kill()
        self.proc.wait(timeout=5)


def test_mavproxy_sees_every_bench_aircraft_and_its_commands_take_effect(
        tmp_path: Path) -> None:
    from hil.bench import Bench
    from hil.scenario import load_scenario

    port = free_port()
    mp = MavProxy(port, tmp_path)
    sc = load_scenario("v3").with_(fdm="pointmass", duration_s=60.0)
    try:
        with Bench(sc, gcs=f"udpout:127.0.0.1:{port}", pace=False) as bench:
            samples: list[Any] = []
            k = 0

            def fly_until(done: Any, limit_s: float) -> bool:
                """Step the bench at about real time until ``done()`` or ``limit_s``."""
                nonlocal k
                t0 = time.monotonic()
                while time.monotonic() - t0 < limit_s:
                    bench.step(k, samples)
                    k += 1
                    time.sleep(0.02)
                    mp.read()
                    if done():
                        return True
                return False

            systems = sorted(i + 1 for i in bench.supervisors)
            seen = fly_until(lambda: all(f"Detected vehicle {s}:1" in mp.out
                                         for s in systems), 30.0)
            assert seen, mp.out[-2000:]
            # return to launch to system 2 only, through MAVProxy's own "long" command
            target = systems[1]
            mp.send(f"vehicle {target}")
            mp.send("long NAV_RETURN_TO_LAUNCH")
            assert fly_until(lambda: "NAV_RETURN_TO_LAUNCH: ACCEPTED" in mp.out, 15.0), \
                mp.out[-2000:]
            fly_until(lambda: False, 0.5)
            modules = {i + 1: s.last.module for i, s in bench.supervisors.items() if s.last}
            # on its way home; or keeping out of a neighbour's personal space on the way
            # (rules/failsafe.clp, when the turn home comes close to one: the bench is
            # paced by the wall clock here, so where it is when the command lands varies)
            last = bench.supervisors[target - 1].last
            assert last is not None
            assert modules[target] is Module.FAILSAFE or (
                "returning home" in last.decision.reason), (modules, last.decision.reason)
            assert all(m is not Module.FAILSAFE for s, m in modules.items() if s != target)
            # agent off to system 3 through MAVProxy's "mode" (MAV_CMD_DO_SET_MODE, 100)
            other = systems[2]
            mp.send(f"vehicle {other}")
            mp.send("mode 100")
            assert fly_until(lambda: not bench.supervisors[other - 1].agent_enabled, 15.0), \
                mp.out[-2000:]
            assert bench.supervisors[target - 1].agent_enabled
            # the leader's route through MAVProxy's "wp load" (a QGC WPL 110 file, altitudes
            # relative to home) and back with "wp list", which saves what it downloaded
            leader = bench.leader_id
            lat, lon = sc.lat, sc.lon
            points = [(lat + 0.004, lon + 0.004, 100.0), (lat + 0.008, lon + 0.002, 110.0),
                      (lat + 0.006, lon - 0.003, 120.0)]
            wpl = tmp_path / "route.txt"
            wpl.write_text("QGC WPL 110\n" + "".join(
                f"{i}\t0\t3\t16\t0\t0\t0\t0\t{a:.7f}\t{o:.7f}\t{z:.1f}\t1\n"
                for i, (a, o, z) in enumerate(points)))
            mp.send("module load wp")
            mp.send(f"vehicle {leader + 1}")
            mp.send(f"wp load {wpl}")
            assert fly_until(lambda: "TYPE_MISSION: ACCEPTED" in mp.out, 15.0), mp.out[-2000:]
            route = bench.supervisors[leader].mission
            assert route is not None
            assert [(round(w.lat_deg, 7), round(w.lon_deg, 7), round(w.alt_m - sc.alt, 3))
                    for w in route.waypoints] == [(round(a, 7), round(o, 7), z)
                                                  for a, o, z in points]
            mp.send("wp list")
            assert fly_until(lambda: "Saved 3 waypoints" in mp.out, 15.0), mp.out[-2000:]
            saved = (tmp_path / "way.txt").read_text().splitlines()[1:]
            back = [float(x) for line in saved for x in line.split("\t")[8:11]]
            want = [v for a, o, z in points for v in (a, o, z + sc.alt)]
            assert back == pytest.approx(want, abs=1e-6)
    finally:
        mp.close()
