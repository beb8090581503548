"""Campaigns on a REAL Ray cluster (issue 14): a local cluster started by ``ray start --head``
on 127.0.0.1 (and stopped) by the test, a tiny campaign flown on it and on the local pool with
the same seeds, identical per-run results; ``--ray auto`` starting a Ray instance of its own;
an unreachable address refused in one line before anything starts.

Ray is an optional extra. Where it is not installed these tests are skipped, except under
``CI=true`` or ``SUPERVISOR_REQUIRE_RAY=1``, where they fail: CI must fly the tiny campaign on
both executors, not pass by skipping one (as the vcan plugin does for SocketCAN).
"""

from __future__ import annotations

import importlib.util
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hil.campaign_run import read_results
from hil.cli.main import main

#: one xdist worker for the lot (tools/test.sh runs --dist loadgroup): one cluster, one pool run
pytestmark = pytest.mark.xdist_group("ray")
_TRUE = {"1", "true", "yes", "on"}
ROOT = Path(__file__).resolve().parents[1]
#: a tiny campaign: four 12 s point-mass flights, both algorithms, a blackout each
SPEC = """[campaign]
name = "tiny"
scenario = "v3_weather_faults"
runs = {runs}
seed = 7

[factors]
fdm = "pointmass"
duration_s = 12
join_s = 6
"formation.count" = 3
"wind.speed" = {{ uniform = [0, 8] }}
"wind.from_deg" = {{ uniform = [0, 360] }}
"link.latency_s" = {{ uniform = [0, 1] }}
"link.loss" = {{ uniform = [0, 0.3] }}
algorithm = {{ choice = ["thesis", "predictive"] }}
"faults[1].at_s" = {{ uniform = [7, 9] }}
"faults[1].duration_s" = {{ uniform = [1, 2] }}
"""


def ray_required() -> bool:
    """Whether a machine without Ray fails these tests (CI) rather than skipping them."""
    return (os.environ.get("CI", "").lower() in _TRUE
            or os.environ.get("SUPERVISOR_REQUIRE_RAY", "").lower() in _TRUE)


def need_ray() -> None:
    """Skip (or, in CI, fail) a test that needs the real ``ray``."""
    if importlib.util.find_spec("ray") is not None:
        return
    why = "ray is not installed (pip install -e '.[ray]')"
    if ray_required():
        pytest.fail(f"{why}, and CI=true / SUPERVISOR_REQUIRE_RAY=1 require the Ray tests")
    pytest.skip(why)


@pytest.fixture(scope="module", autouse=True)
def _ray_or_skip() -> None:
    """Every test here needs Ray: tell before any fixture flies a campaign."""
    need_ray()


def free_port() -> int:
    """A TCP port nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def short_tmp() -> Path:
    """A fresh directory with a short path: Ray puts Unix sockets under it (108-byte limit)."""
    return Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))


def ray_env(temp: Path) -> dict[str, str]:
    """The environment of the cluster and of the campaigns flown on it: a throwaway auth
    token (recent Ray, 2.61 here, wants one; never the user's ~/.ray one), Ray's files under
    ``temp``, no draining on SIGTERM (so ``ray start --block`` stops in seconds), this
    checkout's code."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.update(RAY_AUTH_TOKEN=secrets.token_hex(32), RAY_TMPDIR=str(temp),
               RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S="0", RAY_USAGE_STATS_ENABLED="0",
               PYTHONPATH=os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p))
    return env


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[tuple[str, dict[str, str]]]:
    """A one-node Ray cluster on 127.0.0.1 (2 CPUs), its address and environment. Started
    with ``--block`` in a session of its own and stopped by signalling that one process (not
    ``ray stop``, which stops every Ray on the machine), its process group killed if it
    does not exit."""
    temp = short_tmp()
    env = ray_env(temp)
    port = free_port()
    log = (temp / "ray-start.log").open("wb")
    proc = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
         "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}"],
        stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while b"Ray runtime started" not in (temp / "ray-start.log").read_bytes():
            if proc.poll() is not None or time.monotonic() > deadline:
                tail = (temp / "ray-start.log").read_text(errors="replace")[-2000:]
                pytest.fail(f"ray start did not start (exit {proc.returncode}):\n{tail}")
            time.sleep(0.2)
        yield f"127.0.0.1:{port}", env
    finally:
        proc.send_signal(signal.SIGTERM)  # ray start stops what it started, then exits
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:  # its group is surely still ours: kill it all
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


def campaign(spec: Path, out: Path, env: dict[str, str], *extra: str) -> float:
    """Fly ``spec`` into ``out`` with ``hil-bench campaign`` in a process of its own (Ray's
    driver state stays out of the test process); its wall time (s)."""
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "hil.cli.main", "campaign", str(spec),
                           "--out", str(out), "--no-plots", *extra],
                          env=env, capture_output=True, text=True, timeout=240)
    wall = time.monotonic() - t0
    assert done.returncode == 0, done.stderr[-3000:]
    return wall


def per_run(out: Path) -> dict[int, Any]:
    """Each run's results row and metrics (less the wall-clock figures), as JSON text so
    NaN equals NaN."""
    runs: dict[int, Any] = {}
    for r in read_results(out):
        assert r["status"] == "ok", r.get("traceback")
        m = json.loads((out / "runs" / r["name"] / "metrics.json").read_text())
        del m["wall_s"], m["real_time_factor"]
        runs[r["run"]] = json.dumps({"row": r["row"], "metrics": m}, sort_keys=True)
    return runs


@pytest.fixture(scope="module")
def local_flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[int, Any]]:
    """The tiny campaign flown on the local pool (its spec, its per-run results)."""
    d = tmp_path_factory.mktemp("local")
    spec = d / "tiny.toml"
    spec.write_text(SPEC.format(runs=4), encoding="utf-8")
    wall = campaign(spec, d / "out", ray_env(d), "--workers", "2")
    print(f"tiny campaign on the local pool: {wall:.1f} s")
    return spec, per_run(d / "out")


def test_an_unreachable_ray_address_is_one_line_exit_2_nothing_started(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC.format(runs=2), encoding="utf-8")
    out = tmp_path / "out"
    port = free_port()  # nothing listens there (ray.init alone would retry for minutes)
    t0 = time.monotonic()
    assert main(["campaign", str(spec), "--out", str(out), "--ray", f"127.0.0.1:{port}"]) == 2
    assert time.monotonic() - t0 < 15
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert f"--ray 127.0.0.1:{port}: cannot connect to a Ray cluster" in err
    assert not out.exists()


def test_ray_auto_starts_a_ray_instance_of_its_own_and_gives_the_same_results(
        local_flown: tuple[Path, dict[int, Any]], tmp_path: Path) -> None:
    _, local = local_flown
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC.format(runs=2), encoding="utf-8")  # a run does not depend on runs
    temp = short_tmp()
    try:
        wall = campaign(spec, tmp_path / "auto", ray_env(temp), "--ray", "auto")
        print(f"2 runs with --ray auto (Ray started and stopped by the campaign): {wall:.1f} s")
        assert per_run(tmp_path / "auto") == {i: local[i] for i in (0, 1)}
        assert list(temp.glob("ray/session_*")), "no Ray instance was started under RAY_TMPDIR"
    finally:
        shutil.rmtree(temp, ignore_errors=True)


def test_a_tiny_campaign_on_a_real_ray_cluster_gives_the_local_pools_results(
        ray_cluster: tuple[str, dict[str, str]], local_flown: tuple[Path, dict[int, Any]],
        tmp_path: Path) -> None:
    address, env = ray_cluster
    spec, local = local_flown
    wall = campaign(spec, tmp_path / "ray", env, "--ray", address, "--batch", "2")
    print(f"tiny campaign on Ray at {address}: {wall:.1f} s")
    assert sorted(local) == [0, 1, 2, 3]
    assert per_run(tmp_path / "ray") == local
    # the workers ran the code shipped with the campaign, unpacked in the cluster's session
    temp = Path(env["RAY_TMPDIR"])
    shipped = {p.parent.name for p in temp.glob("session_*/runtime_resources/py_modules_files/"
                                                "*/*/__init__.py")}
    assert {"hil", "supervisor"} <= shipped
