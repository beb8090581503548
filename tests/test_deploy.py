"""deploy/: the units verify, install.sh stages a correct tree idempotently, uninstall undoes it."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest
from networkd_match import unit_items

from supervisor.config import load_config

REPO = Path(__file__).resolve().parents[1]
DEPLOY = REPO / "deploy"
INSTALL = DEPLOY / "install.sh"
UNINSTALL = DEPLOY / "uninstall.sh"
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def sh(*argv: str | Path, check: bool = True) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "DESTDIR"}
    proc = subprocess.run([str(a) for a in argv], capture_output=True, text=True, env=env,
                          timeout=180)
    if check and proc.returncode != 0:
        raise AssertionError(f"{argv} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    return proc


def values(sections: dict[str, list[tuple[str, str]]], section: str, key: str) -> list[str]:
    return [v for k, v in sections.get(section, []) if k == key]


def install(root: Path, *extra: str) -> str:
    return sh("bash", INSTALL, "--destdir", root, *extra).stdout


def systemd_analyze() -> str:
    exe = shutil.which("systemd-analyze")
    if exe is None:
        if IN_CI:
            pytest.fail("systemd-analyze is missing in CI: install the 'systemd' package")
        pytest.skip("systemd-analyze not installed (apt-get install systemd)")
    return exe


def verify_root(root: Path, *units: str) -> None:
    """systemd-analyze verify inside ``root`` (it checks ExecStart= binaries there too)."""
    exe = systemd_analyze()
    host_units = next((p for p in (Path("/usr/lib/systemd/system"), Path("/lib/systemd/system"))
                       if (p / "multi-user.target").exists()), None)
    assert host_units is not None, "systemd is installed but has no unit directory"
    target = root / "usr/lib/systemd/system"
    if not target.exists():
        shutil.copytree(host_units, target, symlinks=True)
    proc = sh(exe, "verify", f"--root={root}", "--man=no", *units, check=False)
    # verify exits 0 on unknown keys, printing a warning: treat any output as failure
    assert proc.returncode == 0 and not proc.stdout.strip() and not proc.stderr.strip(), (
        f"systemd-analyze verify failed ({proc.returncode}):\n{proc.stdout}{proc.stderr}")


def test_scripts_parse() -> None:
    for script in (INSTALL, UNINSTALL, DEPLOY / "libexec/uav-supervisor-on-failure"):
        sh("bash", "-n", script)
    assert "--destdir" in sh("bash", INSTALL, "--help").stdout
    bad = sh("bash", INSTALL, "--destdir", "/tmp/x", "--name", "Bad Name", check=False)
    assert bad.returncode == 2 and "--name 'Bad Name'" in bad.stderr


def test_unit_contents() -> None:
    u = unit_items(DEPLOY / "systemd/uav-supervisor.service")
    one = {k: vs[0] for k in {k for k, _ in u["Service"]}
           if len(vs := values(u, "Service", k)) == 1}
    assert one["Type"] == "notify" and one["NotifyAccess"] == "main"
    assert one["Restart"] == "on-failure" and float(one["WatchdogSec"]) <= 5
    assert one["ExecStartPre"].endswith(
        "supervisor check --config /etc/uav-supervisor/supervisor.toml")
    assert one["ExecStart"].endswith("supervisor run --config /etc/uav-supervisor/supervisor.toml")
    assert one["RestartPreventExitStatus"] == "2"
    assert one["User"] == "uav-supervisor"
    assert values(u, "Unit", "StartLimitBurst") and values(u, "Unit", "StartLimitIntervalSec")
    assert values(u, "Unit", "OnFailure") == ["uav-supervisor-failure@%n.service"]
    for key, want in {"NoNewPrivileges": "yes", "ProtectSystem": "strict", "ProtectHome": "yes",
                      "PrivateTmp": "yes", "RestrictAddressFamilies": "AF_UNIX AF_CAN",
                      "CapabilityBoundingSet": "", "AmbientCapabilities": ""}.items():
        assert one[key] == want, key
    assert (DEPLOY / "systemd/uav-supervisor-failure@.service").exists()
    net = unit_items(DEPLOY / "network/80-can0.network")
    assert values(net, "Match", "Name") == ["can0"]
    assert values(net, "CAN", "BitRate") == ["500K"]
    assert not values(net, "CAN", "RestartSec")  # refused by slcan and gs_usb: link down
    hat = unit_items(DEPLOY / "network/79-can0-restart.network")
    assert values(hat, "Match", "Driver") == ["mcp251x mcp251xfd"]
    assert values(hat, "CAN", "RestartSec") == ["100ms"]
    sysctl = (DEPLOY / "sysctl.d/60-uav-supervisor-can.conf").read_text()
    assert "net.core.rmem_default = 1048576" in sysctl and "net.core.rmem_max" in sysctl


def test_example_config_loads() -> None:
    cfg = load_config(DEPLOY / "supervisor.toml.example")
    assert cfg.can.interface == "socketcan" and cfg.can.channel == "can0"
    assert cfg.can.bitrate == 500_000
    assert cfg.timeouts.ready_grace_s < 30  # below the unit's TimeoutStartSec


EXPECTED = [
    "etc/systemd/system/uav-supervisor.service",
    "etc/systemd/system/uav-supervisor-failure@.service",
    "etc/systemd/network/79-can0-restart.network",
    "etc/systemd/network/80-can0.network",
    "etc/sysctl.d/60-uav-supervisor-can.conf",
    "etc/sysusers.d/uav-supervisor.conf",
    "etc/uav-supervisor/supervisor.toml",
    "etc/uav-supervisor/supervisor.toml.example",
    "opt/uav-supervisor/libexec/uav-supervisor-on-failure",
    "opt/uav-supervisor/share/doc/README.md",
]


def test_install_twice_is_idempotent_and_keeps_edited_config(tmp_path: Path) -> None:
    root = tmp_path / "root"
    first = install(root, "--no-venv")
    for rel in EXPECTED:
        assert (root / rel).is_file(), rel
    assert os.access(root / "opt/uav-supervisor/libexec/uav-supervisor-on-failure", os.X_OK)
    assert "skip (destdir): systemd-sysusers" in first  # nothing ran on the host
    assert "skip (destdir): systemctl enable uav-supervisor.service" in first
    conf = root / "etc/uav-supervisor/supervisor.toml"
    assert conf.read_text() == (DEPLOY / "supervisor.toml.example").read_text()
    assert oct(conf.stat().st_mode & 0o777) == "0o640"
    snapshot = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    # the user edits the config and the can0 bitrate
    conf.write_text(conf.read_text().replace('name = "uav1"', 'name = "uav2"'))
    net = root / "etc/systemd/network/80-can0.network"
    net.write_text(net.read_text().replace("BitRate=500K", "BitRate=250K"))
    second = install(root, "--no-venv")
    assert "kept (edited): /etc/uav-supervisor/supervisor.toml" in second
    assert "kept (edited): /etc/systemd/network/80-can0.network" in second
    assert "installed:" not in second  # nothing new the second time
    assert 'name = "uav2"' in conf.read_text() and "BitRate=250K" in net.read_text()
    after = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    assert set(after) == set(snapshot)
    changed = {p.relative_to(root).as_posix() for p in after if after[p] != snapshot[p]}
    assert changed == {"etc/uav-supervisor/supervisor.toml", "etc/systemd/network/80-can0.network"}


def test_install_with_name_and_prefix(tmp_path: Path) -> None:
    root = tmp_path / "root"
    install(root, "--no-venv", "--name", "sup-a", "--prefix", "/srv/sup-a/")
    unit = root / "etc/systemd/system/sup-a.service"
    u = unit_items(unit)
    assert values(u, "Service", "ExecStart") == [
        "/srv/sup-a/venv/bin/supervisor run --config /etc/sup-a/supervisor.toml"]
    assert values(u, "Service", "User") == ["sup-a"]
    assert values(u, "Service", "StateDirectory") == ["sup-a"]
    assert values(u, "Unit", "OnFailure") == ["sup-a-failure@%n.service"]
    hook = unit_items(root / "etc/systemd/system/sup-a-failure@.service")
    assert values(hook, "Service", "ExecStart") == ["/srv/sup-a/libexec/sup-a-on-failure %i"]
    assert "uav-supervisor" not in unit.read_text()
    assert (root / "srv/sup-a/libexec/sup-a-on-failure").exists()
    assert (root / "etc/sup-a/supervisor.toml").exists()
    assert "u sup-a " in (root / "etc/sysusers.d/sup-a.conf").read_text()


def test_units_verify_in_installed_root(tmp_path: Path) -> None:
    root = tmp_path / "root"
    install(root, "--no-venv")
    # --no-venv: stand in for the venv's entry point so verify can check ExecStart=
    exe = root / "opt/uav-supervisor/venv/bin/supervisor"
    exe.parent.mkdir(parents=True)
    exe.write_text("#!/bin/sh\nexit 0\n")
    exe.chmod(0o755)
    verify_root(root, "uav-supervisor.service", "uav-supervisor-failure@uav-supervisor.service")
    # and verify really checks: a unit whose ExecStart= does not exist fails
    exe.unlink()
    with pytest.raises(AssertionError, match="not executable"):
        verify_root(root, "uav-supervisor.service")


def test_sysusers_creates_the_service_user(tmp_path: Path) -> None:
    exe = shutil.which("systemd-sysusers")
    if exe is None:
        pytest.skip("systemd-sysusers not installed")
    root = tmp_path / "root"
    install(root, "--no-venv")
    sh(exe, f"--root={root}")  # reads <root>/etc/sysusers.d/*.conf
    passwd = (root / "etc/passwd").read_text().splitlines()
    entry = next(line for line in passwd if line.startswith("uav-supervisor:"))
    assert entry.endswith(":/var/lib/uav-supervisor:/usr/sbin/nologin")
    assert int(entry.split(":")[2]) < 1000  # a system user
    assert any(g.startswith("uav-supervisor:") for g in (root / "etc/group").read_text().split())


def test_uninstall_keeps_config_unless_purged(tmp_path: Path) -> None:
    root = tmp_path / "root"
    install(root, "--no-venv")
    out = sh("bash", UNINSTALL, "--destdir", root).stdout
    assert "skip (destdir): systemctl disable --now uav-supervisor.service" in out
    assert not (root / "etc/systemd/system/uav-supervisor.service").exists()
    assert not (root / "opt/uav-supervisor").exists()
    assert (root / "etc/uav-supervisor/supervisor.toml").exists()
    sh("bash", UNINSTALL, "--destdir", root, "--purge")
    assert not (root / "etc/uav-supervisor").exists()
    assert not (root / "etc/systemd/network/80-can0.network").exists()
    assert not (root / "etc/systemd/network/79-can0-restart.network").exists()


#: 80-can0.network as shipped before issue 11 (RestartSec=100ms for every driver).
OLD_CAN0 = """\
# systemd-networkd brings up can0 at boot with the contract's bitrate (see deploy/README.md).
# Installed to /etc/systemd/network/; needs: systemctl enable --now systemd-networkd
#
# The bitrate must match the autopilot's and the [can] bitrate in supervisor.toml (the
# supervisor only reports SocketCAN's bitrate, it cannot set it without privileges).

[Match]
Name=can0

[Link]
# The supervisor does not need can0 for the system to count as "online".
RequiredForOnline=no

[CAN]
BitRate=500K
# After bus-off the controller restarts by itself 100 ms later instead of staying off.
RestartSec=100ms
"""


def test_upgrade_replaces_the_old_shipped_can0_file_and_warns_about_an_edited_one(
        tmp_path: Path) -> None:
    import hashlib
    old = OLD_CAN0
    assert hashlib.sha256(old.encode()).hexdigest() in INSTALL.read_text()
    root = tmp_path / "root"
    net = root / "etc/systemd/network/80-can0.network"
    net.parent.mkdir(parents=True)
    net.write_text(old)
    out = install(root, "--no-venv")
    assert "replacing an earlier release's unedited /etc/systemd/network/80-can0.network" in out
    assert net.read_text() == (DEPLOY / "network/80-can0.network").read_text()
    assert "warning" not in out
    net.write_text(old.replace("BitRate=500K", "BitRate=250K"))  # edited: kept, with a warning
    out = install(root, "--no-venv")
    assert "kept (edited): /etc/systemd/network/80-can0.network" in out
    assert "warning: /etc/systemd/network/80-can0.network sets RestartSec=" in out


def test_on_failure_reporter(tmp_path: Path) -> None:
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "systemctl").write_text(
        "#!/bin/sh\ncase \"$2\" in\n"
        "  --property=Result) echo watchdog ;;\n"
        "  --property=ExecMainCode) echo 2 ;;\n"
        "  --property=ExecMainStatus) echo 6 ;;\n"
        "  --property=NRestarts) echo 5 ;;\nesac\n")
    (bin_dir / "journalctl").write_text(
        "#!/bin/sh\necho '<4>supervisor.io: telemetry stale for 1.2 s'\n")
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}")
    proc = subprocess.run([str(DEPLOY / "libexec/uav-supervisor-on-failure"),
                           "uav-supervisor.service"], capture_output=True, text=True, env=env,
                          timeout=30, check=True)
    lines = proc.stdout.splitlines()
    assert lines[0] == ("<3>uav-supervisor.service failed: the control loop stopped pinging the "
                        "watchdog (hung) and was killed (result=watchdog code=2 status=6 "
                        "restarts=5)")
    assert lines[1] == "<4>  last warning: supervisor.io: telemetry stale for 1.2 s"


@pytest.mark.slow
def test_install_with_venv_runs_the_supervisor(tmp_path: Path) -> None:
    """A real venv with the project pip-installed from this repository (15-25 s here)."""
    root = tmp_path / "root"
    out = install(root)
    assert "installed: /opt/uav-supervisor/venv (supervisor " in out
    exe = root / "opt/uav-supervisor/venv/bin/supervisor"
    assert "check" in sh(exe, "--help").stdout
    assert "doctor" in sh(exe, "--help").stdout
    # the installed package carries its rules' test cases, and they pass
    cases = sh(exe, "rules", "test", "-q")
    assert cases.returncode == 0 and " cases passed" in cases.stdout, cases.stdout
    assert int(cases.stdout.split("/")[0].split()[-1]) >= 40
    verify_root(root, "uav-supervisor.service")


def test_installed_config_with_shipped_formation_checks(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What ExecStartPre= runs (systemd sets $STATE_DIRECTORY), on the installed config with
    a shipped formation enabled: aircraft "uav1" (id 1) must say which entry is its own (it
    used to fly drone "2", id 1, without a word)."""
    import sys

    root = tmp_path / "root"
    install(root, "--no-venv")
    (tmp_path / "state").mkdir()
    monkeypatch.setenv("STATE_DIRECTORY", str(tmp_path / "state"))
    conf = root / "etc/uav-supervisor/supervisor.toml"
    text = conf.read_text()
    assert '# file = "formations/v_3.json"' in text
    conf.write_text(text.replace('# file = "formations/v_3.json"', 'file = "formations/v_3.json"'))
    exe = Path(sys.executable).with_name("supervisor")
    proc = sh(exe, "check", "--config", conf, check=False)
    assert proc.returncode == 2 and "formation.drone: 'uav1' is not a drone" in proc.stderr
    conf.write_text(conf.read_text().replace('# drone = "2"', 'drone = "2"'))
    proc = sh(exe, "check", "--config", conf, check=False)
    assert proc.returncode == 0, proc.stderr
    conf.write_text(conf.read_text().replace("bitrate = 500000", "bitrate = 123"))
    proc = sh(exe, "check", "--config", conf, check=False)
    assert proc.returncode == 2 and "can.bitrate: 123" in proc.stderr


_COMMENTED_KEY = re.compile(r"^# ?(?P<key>[a-z_]+) = (?P<value>.+?)(?:\s+# .*)?$")


def example_with_every_key(dest: Path) -> Path:
    """The example config with every commented ``# key = value`` line set, in ``dest`` with
    the files it names (the installed formations, a mission, rules, the DBC)."""
    from supervisor.config import _SCHEMA

    lines, section, seen = [], "", set()
    for line in (DEPLOY / "supervisor.toml.example").read_text().splitlines():
        if line.startswith("["):
            section = line.strip("[]")
        m = _COMMENTED_KEY.match(line)
        if m:
            line = f"{m['key']} = {m['value']}"
        key = line.split("=", 1)[0].strip()
        if "=" in line and not line.startswith("#"):
            seen.add(f"{section}.{key}")
        lines.append(line)
    known = {f"{s}.{k}" for s, keys in _SCHEMA.items() for k in keys}
    assert seen == known, f"keys not in the example: {sorted(known - seen)}"
    data = REPO / "supervisor" / "data"
    (dest / "formations").mkdir()
    shutil.copy(data / "formations" / "v_3.json", dest / "formations")
    (dest / "missions").mkdir()
    shutil.copy(data / "missions" / "field_box.toml", dest / "missions")
    shutil.copytree(data / "rules", dest / "rules", ignore=shutil.ignore_patterns("tests"))
    shutil.copy(data / "uav_formation.dbc", dest)
    (dest / "state").mkdir()
    path = dest / "supervisor.toml"
    from supervisor.gcs import keys

    keys.generate(dest / "fleet.key")
    path.write_text("\n".join(lines).replace('dir = "/var/lib/uav-supervisor"', 'dir = "state"')
                    .replace('"/etc/uav-supervisor/fleet.key"', '"fleet.key"') + "\n")
    return path


def test_example_config_with_every_key_set_checks(tmp_path: Path) -> None:
    from supervisor.cli.cmd_check import check_all

    assert check_all(str(example_with_every_key(tmp_path))) == []


def test_example_config_with_every_key_set_runs(tmp_path: Path) -> None:
    """``supervisor run`` starts on it (on a virtual bus), reports READY and stops cleanly."""
    import contextlib
    import socket
    import sys
    import time

    path = example_with_every_key(tmp_path)
    text = path.read_text().replace('interface = "socketcan"', 'interface = "virtual"')
    path.write_text(text.replace("ready_grace_s = 10.0", "ready_grace_s = 0.5"))
    notify = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(notify)
    sock.settimeout(0.2)
    env = {k: v for k, v in os.environ.items() if not k.startswith("WATCHDOG_")}
    env.update(NOTIFY_SOCKET=notify, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, "-m", "supervisor.cli.main", "run", "--config",
                             str(path)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        got, deadline = "", time.monotonic() + 20.0
        while "READY=1" not in got:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            with contextlib.suppress(TimeoutError):
                got = sock.recv(4096).decode()
    finally:
        sock.close()
        proc.terminate()
        _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert "Traceback" not in err


def _run_on_failure(tmp_path: Path, props: dict[str, str]) -> str:
    """The OnFailure reporter against stub systemctl/journalctl (the unit's properties as
    'systemctl show' prints them; journalctl prints its arguments)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(parents=True)
    cases = "\n".join(f'  --property={k}) printf "%s\\n" {shlex.quote(v)} ;;'
                      for k, v in props.items())
    (bin_dir / "systemctl").write_text(
        f'#!/bin/sh\ncase "$2" in\n{cases}\n  *) echo "" ;;\nesac\n')
    (bin_dir / "journalctl").write_text('#!/bin/sh\necho "<4>journalctl $*"\n')
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}")
    proc = subprocess.run(["sh", str(DEPLOY / "libexec/uav-supervisor-on-failure"),
                           "uav-supervisor.service"], capture_output=True, text=True,
                          env=env, check=True)
    return proc.stdout


def test_on_failure_names_a_refused_start_and_only_this_runs_warnings(tmp_path: Path) -> None:
    out = _run_on_failure(tmp_path, {
        "Result": "exit-code", "ExecMainCode": "0", "ExecMainStatus": "0", "NRestarts": "0",
        "InvocationID": "0123abcd",
        "ExecStartPre": "{ path=/opt/uav-supervisor/venv/bin/supervisor ; argv[]=/opt/uav-"
                        "supervisor/venv/bin/supervisor check --config /etc/uav-supervisor/"
                        "supervisor.toml ; ignore_errors=no ; start_time=[n/a] ; stop_time=["
                        "n/a] ; pid=812 ; code=exited ; status=2 }"})
    first, *rest = out.splitlines()
    assert first.startswith("<3>uav-supervisor.service failed: its start check "
                            "(ExecStartPre) exited with status 2: a config, formation or "
                            "rule file is invalid")
    assert "status=2" in first
    assert rest == ["<4>  last warning: journalctl --no-pager --priority=warning --lines=5 "
                    "--output=cat _SYSTEMD_INVOCATION_ID=0123abcd"]


def test_on_failure_reports_the_main_process_exit_and_the_watchdog(tmp_path: Path) -> None:
    out = _run_on_failure(tmp_path, {
        "Result": "exit-code", "ExecMainCode": "1", "ExecMainStatus": "1", "NRestarts": "5",
        "InvocationID": "ff", "ExecStartPre": "{ path=x ; code=exited ; status=0 }"})
    assert ("failed: the supervisor exited with status 1: an unexpected error (its Python "
            "traceback is in the journal) (result=exit-code code=1 status=1 restarts=5)") in out
    out = _run_on_failure(tmp_path / "w", {"Result": "watchdog", "ExecMainStatus": "6"})
    assert "stopped pinging the watchdog" in out and "--unit=uav-supervisor.service" in out


def test_on_failure_after_the_start_limit_gives_the_last_runs_exit(tmp_path: Path) -> None:
    """start-limit-hit is why systemd gave up; how the last run ended is why it failed."""
    out = _run_on_failure(tmp_path, {
        "Result": "start-limit-hit", "ExecMainCode": "1", "ExecMainStatus": "1",
        "NRestarts": "4", "InvocationID": "ab"})
    assert ("failed: it failed too often in a row and systemd stopped restarting it; the "
            "last run: the supervisor exited with status 1: an unexpected error") in out
    out = _run_on_failure(tmp_path / "pre", {
        "Result": "start-limit-hit", "ExecMainCode": "0", "ExecMainStatus": "0",
        "InvocationID": "ab", "ExecStartPre": "{ path=x ; pid=9 ; code=exited ; status=2 }"})
    assert ("the last run: its start check (ExecStartPre) exited with status 2: a config, "
            "formation or rule file is invalid") in out and "status=2 " in out
    out = _run_on_failure(tmp_path / "sig", {
        "Result": "start-limit-hit", "ExecMainCode": "2", "ExecMainStatus": "9"})
    assert "the last run: the supervisor was killed by signal 9 (SIGKILL)" in out
    out = _run_on_failure(tmp_path / "dump", {"Result": "core-dump", "ExecMainCode": "3",
                                              "ExecMainStatus": "11"})
    assert "failed: the supervisor crashed (core dump, signal 11 (SIGSEGV))" in out


def test_on_failure_without_an_invocation_id_reads_the_journal_since_the_last_start(
        tmp_path: Path) -> None:
    out = _run_on_failure(tmp_path, {
        "Result": "exit-code", "ExecMainCode": "1", "ExecMainStatus": "2",
        "InactiveExitTimestamp": "Tue 2026-12-22 15:12:22 UTC",
        "ExecMainStartTimestamp": "Tue 2026-12-22 15:12:23 UTC"})
    assert "exited with status 2: a config, formation or rule file is invalid" in out
    assert ("last warning: journalctl --no-pager --unit=uav-supervisor.service "
            "--since=Tue 2026-12-22 15:12:22 UTC --priority=warning") in out
    assert "--boot" not in out


def test_installed_rules_come_with_their_test_cases(tmp_path: Path) -> None:
    """A config that runs the installed copy of the rules (dir = "rules") has cases for
    'supervisor rules test', which without a directory takes the config's rules and says so."""
    import sys

    root = tmp_path / "root"
    install(root, "--no-venv")
    rules = root / "etc/uav-supervisor/rules"
    shipped = sorted(p.name for p in (REPO / "rules" / "tests").glob("*.toml"))
    assert shipped and sorted(p.name for p in (rules / "tests").glob("*.toml")) == shipped
    conf = root / "etc/uav-supervisor/supervisor.toml"
    text = conf.read_text()
    assert '# dir = "rules"' in text
    conf.write_text(text.replace('# dir = "rules"', 'dir = "rules"'))
    proc = subprocess.run([sys.executable, "-m", "supervisor.cli.main", "rules", "test", "-q",
                           "--config", str(conf)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"rules: {rules} (the rules {conf} runs with)" in proc.stderr
    assert " cases passed" in proc.stdout and "no test case files" not in proc.stdout


def test_wait_online_is_disabled_unless_networkd_runs_other_links(tmp_path: Path) -> None:
    """Where networkd runs only can0 (never 'online': no address, RequiredForOnline=no),
    systemd-networkd-wait-online would hold network-online.target for its 2 minute timeout,
    NetworkManager or not; where an administrator has networkd run other links it waits for
    those and stays. On the host, NetworkManager running the other links also disables it."""
    root = tmp_path / "root"
    out = install(root, "--no-venv")
    assert "networkd runs only can0" in out
    assert "skip (destdir): systemctl disable systemd-networkd-wait-online.service" in out
    net = root / "etc/systemd/network"
    (net / "10-eth0.network").write_text("[Match]\nName=eth0\n\n[Network]\nDHCP=yes\n")
    (net / "20-masked.network").symlink_to("/dev/null")
    out = install(root, "--no-venv")
    assert ("kept: systemd-networkd-wait-online (networkd also runs "
            "/etc/systemd/network/10-eth0.network; can0 is RequiredForOnline=no)") in out
    assert "disable systemd-networkd-wait-online" not in out
    # our own links never count as online, and NetworkManager is asked about on the host
    for name in ("79-can0-restart.network", "80-can0.network"):
        assert values(unit_items(net / name), "Link",
                      "RequiredForOnline") == ["no"]
    script = INSTALL.read_text()
    assert "systemctl is-enabled --quiet NetworkManager.service" in script


def _fleet(tmp_path: Path) -> Path:
    """A planned fleet directory (supervisor fleet plan) of three aircraft."""
    from supervisor.cli.main import main

    shutil.copy(REPO / "hil/scenarios/missions/field_1km2.toml", tmp_path / "field.toml")
    (tmp_path / "fleet.toml").write_text(
        'name = "north"\n[formation]\nkind = "v"\n[survey]\narea = "field.toml"\n'
        "alt = 300.0\nswath = 40.0\n"
        + "".join(f'[[aircraft]]\nid = {i}\nname = "{n}"\n'
                  for i, n in enumerate(("alpha", "bravo", "charlie"))))
    out = tmp_path / "fleet"
    assert main(["fleet", "plan", str(tmp_path / "fleet.toml"), "--out", str(out)]) == 0
    return out


def test_install_bundle_deploys_one_aircraft_and_keeps_the_replaced_config(
        tmp_path: Path) -> None:
    """``--bundle fleet/aircraft-NAME``: checked with the supervisor on PATH, then its
    config, formation, mission and rules replace the installed ones (kept in previous/)."""
    import sys

    fleet = _fleet(tmp_path)
    root = tmp_path / "root"
    conf = root / "etc/uav-supervisor"
    env_path = f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}"
    run = subprocess.run(["bash", str(INSTALL), "--destdir", str(root), "--no-venv",
                          "--bundle", str(fleet / "aircraft-bravo")], capture_output=True,
                         text=True, timeout=300, env=dict(os.environ, PATH=env_path))
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"checked: bundle {fleet / 'aircraft-bravo'}" in run.stdout
    cfg = load_config(conf / "supervisor.toml")
    assert cfg.aircraft_id == 1 and cfg.formation_drone == "bravo"
    assert cfg.formation_file == conf / "formation.json" and cfg.mission_file is not None
    assert (conf / "fleet.json").is_file() and (conf / "rules/failsafe.clp").is_file()
    assert sorted(p.name for p in (conf / "rules/tests").glob("*.toml")) == \
        sorted(p.name for p in (REPO / "rules/tests").glob("*.toml"))
    # the shipped default it replaced is kept
    assert "[aircraft]" in (conf / "previous/supervisor.toml").read_text()
    # the deployed copy checks where it was installed
    chk = subprocess.run([sys.executable, "-m", "supervisor.cli.main", "check", "--config",
                          str(conf / "supervisor.toml")], capture_output=True, text=True,
                         timeout=300, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert chk.returncode == 0, chk.stdout + chk.stderr

    # a broken bundle: nothing of it is installed, the deployed one stays
    (fleet / "aircraft-charlie/formation.json").write_text("{ not json")
    before = (conf / "supervisor.toml").read_text()
    bad = subprocess.run(["bash", str(INSTALL), "--destdir", str(root), "--no-venv",
                          "--bundle", str(fleet / "aircraft-charlie")], capture_output=True,
                         text=True, timeout=300, env=dict(os.environ, PATH=env_path))
    assert bad.returncode != 0
    assert "does not check" in bad.stderr and "nothing of it installed" in bad.stderr
    assert "formation.json" in bad.stderr
    assert (conf / "supervisor.toml").read_text() == before
    missing = sh("bash", INSTALL, "--destdir", root, "--no-venv", "--bundle", tmp_path,
                 check=False)
    assert missing.returncode != 0 and "no supervisor.toml there" in missing.stderr
