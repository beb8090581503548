"""A user who is not root meets root-only files and devices (issue 11, item 10): check,
doctor and rules say in one line what they tried, that it needs root or membership of the
path's group, and the command to run with sudo, instead of a bare "Permission denied"."""

from __future__ import annotations

import grp
import os
import pwd
from pathlib import Path

import can
import pytest
import serial

from supervisor.cli.main import main
from supervisor.privilege import denied_cause, guard, needs_root, sudo_command

REPO = Path(__file__).resolve().parents[1]
GROUP = grp.getgrgid(os.getgid()).gr_name
OWNER = pwd.getpwuid(os.getuid()).pw_name


@pytest.fixture
def not_root(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """This process looks like an ordinary user who cannot enter ``tmp_path/etc`` (mode
    0750, like /etc/uav-supervisor); the tests run as root, so access is faked."""
    etc = tmp_path / "etc"
    etc.mkdir(mode=0o750)
    etc.chmod(0o750)
    real_access = os.access
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: (
        False if Path(p) == etc or etc in Path(p).parents else real_access(p, mode, **kw)))
    monkeypatch.setattr("sys.argv", ["/opt/uav-supervisor/venv/bin/supervisor", "check"])
    return etc


def deny(monkeypatch: pytest.MonkeyPatch, under: Path) -> None:
    """Reading any file under ``under`` fails as it would for a user outside its group."""
    real = Path.read_text

    def read_text(self: Path, *a: object, **kw: object) -> str:
        if under in self.parents:
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, *a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(Path, "read_text", read_text)


def test_the_guard_is_the_first_directory_the_user_cannot_enter(
        not_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    where = guard(not_root / "supervisor.toml")
    assert where is not None and where.path == not_root and where.group_may
    assert str(where) == f"{not_root} is {OWNER}:{GROUP}, mode 0750"
    private = not_root.parent / "private"
    private.mkdir(mode=0o700)
    private.chmod(0o700)
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != private)
    assert needs_root(private / "key", argv=["supervisor", "check"]) == (
        f"needs root ({private} is {OWNER}:{GROUP}, mode 0700, not open to its group); "
        "run: sudo supervisor check")
    assert sudo_command(["/opt/x/venv/bin/supervisor", "rules", "test"]) == (
        "sudo /opt/x/venv/bin/supervisor rules test")
    wrapped = can.CanInitializationError("could not open")
    wrapped.__cause__ = serial.SerialException(13, "could not open port /dev/ttyACM0")
    assert isinstance(denied_cause(wrapped), OSError)
    assert denied_cause(ValueError("x")) is None


def test_check_of_a_root_only_config_says_to_use_sudo(
        not_root: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    conf = not_root / "supervisor.toml"
    conf.write_text((REPO / "deploy" / "supervisor.toml.example").read_text())
    deny(monkeypatch, not_root)
    monkeypatch.setattr("sys.argv", ["/opt/uav-supervisor/venv/bin/supervisor", "check",
                                     "--config", str(conf)])
    assert main(["check", "--config", str(conf)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].endswith(
        f"{conf}: cannot read config file: Permission denied: needs root or membership of "
        f"group '{GROUP}' ({not_root} is {OWNER}:{GROUP}, mode 0750); run: sudo "
        f"/opt/uav-supervisor/venv/bin/supervisor check --config {conf}"), err


def test_rules_test_without_access_to_the_service_config_says_to_use_sudo(
        not_root: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from supervisor.cli import cmd_rules

    conf = not_root / "supervisor.toml"
    monkeypatch.setattr(cmd_rules, "SERVICE_CONFIG", conf)
    real_stat = Path.stat

    def stat(self: Path, **kw: bool) -> os.stat_result:
        if not_root in self.parents:
            raise PermissionError(13, "Permission denied", str(self))
        return real_stat(self, **kw)

    monkeypatch.setattr(Path, "stat", stat)
    monkeypatch.setattr("sys.argv", ["/opt/uav-supervisor/venv/bin/supervisor", "rules",
                                     "test"])
    assert main(["rules", "test"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"supervisor: error: {conf}: cannot tell which rules the service runs "
                   f"with: Permission denied: needs root or membership of group '{GROUP}' "
                   f"({not_root} is {OWNER}:{GROUP}, mode 0750); run: sudo "
                   "/opt/uav-supervisor/venv/bin/supervisor rules test")


def test_doctor_on_a_serial_adapter_it_may_not_open_names_the_group(
        not_root: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    tty = not_root / "ttyACM0"  # stands for /dev/ttyACM0, root:dialout 0660
    tty.write_text("")

    def bus(**kw: object) -> can.BusABC:
        try:
            raise serial.SerialException(13, f"could not open port {tty}: [Errno 13] "
                                             f"Permission denied: '{tty}'")
        except serial.SerialException as exc:
            raise can.CanInitializationError("could not open port") from exc

    monkeypatch.setattr(can, "Bus", bus)
    argv = ["doctor", "--interface", "slcan", "--channel", f"{tty}@115200", "--seconds", "1"]
    monkeypatch.setattr("sys.argv", ["/opt/uav-supervisor/venv/bin/supervisor", *argv])
    assert main(argv) == 1
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if "cannot open CAN interface" in x)
    assert line.endswith(
        f"cannot open CAN interface 'slcan' channel '{tty}@115200': permission denied "
        f"opening {tty}: needs root or membership of group '{GROUP}' ({not_root} is "
        f"{OWNER}:{GROUP}, mode 0750); run: sudo /opt/uav-supervisor/venv/bin/supervisor "
        + " ".join(argv)), line


def test_any_other_permission_error_is_one_line_not_a_traceback(
        not_root: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from supervisor.cli import cmd_rules

    def templates(args: object) -> int:
        raise PermissionError(13, "Permission denied", str(not_root / "x"))

    monkeypatch.setattr(cmd_rules, "run_templates", templates)
    monkeypatch.setattr("sys.argv", ["/usr/bin/supervisor", "rules", "templates"])
    assert main(["rules", "templates"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"supervisor: error: cannot access {not_root / 'x'}: Permission "
                          f"denied: needs root or membership of group '{GROUP}'"), err
    assert err.endswith("; run: sudo /usr/bin/supervisor rules templates")
