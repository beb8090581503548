"""pytest plugin: run the ``vcan`` tests on a real SocketCAN bus, under User-Mode Linux if need be.

Tests marked ``vcan`` need kernel SocketCAN with ``vcan0`` (``vcan1``..``vcan3`` for multi-bus
tests). Where such an interface exists they simply run. Where it does not (the development and
CI machines' kernels have no CAN support), this plugin deselects them from the host run and runs
them all in ONE User-Mode Linux boot (``tools/uml/run-in-uml.sh -- python -m pytest -m vcan
<the same node ids>``), reported as a single synthetic test ``vcan-under-uml`` that passes or
fails with the inner run and shows the inner output when it fails. The inner counts are printed
in the terminal summary, and written as JSON to ``$SUPERVISOR_VCAN_REPORT`` if that is set, so a
CI script can check that vcan tests really ran.

If UML cannot be used here, the synthetic test fails with the reason when ``CI=true`` or
``SUPERVISOR_REQUIRE_VCAN=1``, and is skipped with the reason otherwise. Inside the guest
(``SUPERVISOR_IN_UML=1``) the plugin never starts UML again.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pytest

MARK = "vcan"
SYNTHETIC_NAME = "vcan-under-uml"
COUNTS_PROPERTY = "vcan_counts"
RUNNER = Path(__file__).resolve().parent.parent / "tools" / "uml" / "run-in-uml.sh"
_TRUE = {"1", "true", "yes", "on"}


@dataclass
class VcanCounts:
    """What the vcan tests did, wherever they ran."""

    where: str
    passed: int = 0
    failed: int = 0
    skipped: int = 0
    errors: int = 0
    seconds: float = 0.0
    note: str = ""

    @property
    def line(self) -> str:
        text = (f"vcan tests ({self.where}): {self.passed} passed, {self.failed} failed, "
                f"{self.skipped} skipped, {self.errors} errors in {self.seconds:.1f}s")
        return text + (f" ({self.note})" if self.note else "")


_counts_key = pytest.StashKey[VcanCounts]()


def vcan_available(channel: str = "vcan0") -> bool:
    """True if a SocketCAN interface ``channel`` exists and a raw CAN socket can bind to it."""
    if not Path("/sys/class/net", channel).exists() or not hasattr(socket, "AF_CAN"):
        return False
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
            s.bind((channel,))
    except OSError:
        return False
    return True


def vcan_required() -> bool:
    """Whether a run without vcan tests is a failure (CI, or asked for explicitly)."""
    return (os.environ.get("CI", "").lower() in _TRUE
            or os.environ.get("SUPERVISOR_REQUIRE_VCAN", "").lower() in _TRUE)


def in_uml() -> bool:
    """True inside the User-Mode Linux guest started by tools/uml/run-in-uml.sh."""
    return os.environ.get("SUPERVISOR_IN_UML") == "1"


def uml_timeout_s() -> int:
    """How long the whole UML run may take (``SUPERVISOR_UML_TIMEOUT``, default 900 s)."""
    try:
        return max(30, int(os.environ.get("SUPERVISOR_UML_TIMEOUT", "900")))
    except ValueError:
        return 900


def uml_unusable_reason() -> str | None:
    """None if UML can be booted here, else the runner's one-line reason."""
    if not RUNNER.is_file():
        return f"UML runner {RUNNER} missing"
    try:
        proc = subprocess.run(["bash", str(RUNNER), "--check"], capture_output=True, text=True,
                              timeout=60, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"UML runner check failed: {exc}"
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        return lines[-1] if lines else f"UML runner check exited {proc.returncode}"
    return None


def _junit_counts(path: Path) -> dict[str, int] | None:
    """Totals of a pytest JUnit XML report, or None if it is missing or unreadable."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return None
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    total = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0}
    for suite in suites:
        for k in total:
            total[k] += int(suite.get(k, "0"))
    return total


def _host_dir_visible_in_guest() -> Path:
    """A temporary directory the guest sees too (it mounts its own /dev, /run, /proc, /sys)."""
    base = Path(os.environ.get("TMPDIR") or "/tmp")
    if base.parts[1:2] and base.parts[1] in ("dev", "run", "proc", "sys"):
        base = Path("/tmp")
    return base


class UmlRunFailed(Exception):
    """The inner pytest run under UML failed; carries its output."""

    def __init__(self, summary: str, output: str) -> None:
        super().__init__(summary)
        self.summary = summary
        self.output = output


class UmlVcanItem(pytest.Item):
    """One synthetic test that runs every selected ``vcan`` test in one UML boot."""

    def __init__(self, *, nodeids: list[str], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.nodeids = nodeids

    def runtest(self) -> None:
        counts = VcanCounts(where="User-Mode Linux")
        self.config.stash[_counts_key] = counts
        try:
            self._run_in_uml(counts)
        finally:
            # the report carries the counts to pytest-xdist's controller, which prints them
            self.user_properties.append((COUNTS_PROPERTY, asdict(counts)))

    def _run_in_uml(self, counts: VcanCounts) -> None:
        reason = uml_unusable_reason()
        if reason is not None:
            counts.note = f"not run: {reason}"
            if vcan_required():
                pytest.fail(f"{len(self.nodeids)} vcan tests could not run: {reason}",
                            pytrace=False)
            pytest.skip(f"{len(self.nodeids)} vcan tests need SocketCAN: {reason}")
        rootdir = Path(str(self.config.rootpath))
        report_dir = _host_dir_visible_in_guest()
        junit = report_dir / f"vcan-under-uml-{os.getpid()}-{time.monotonic_ns()}.xml"
        inner = [sys.executable, "-m", "pytest", "-m", MARK, "-q", "-rfEs",
                 "-p", "no:cacheprovider", f"--junitxml={junit}", *self.nodeids]
        timeout = uml_timeout_s()
        cmd = ["bash", str(RUNNER), "--timeout", str(timeout), "--", *inner]
        env = {k: v for k, v in os.environ.items()
               if k not in ("SUPERVISOR_VCAN_REPORT", "PYTEST_ADDOPTS", "PYTEST_CURRENT_TEST")}
        t0 = time.monotonic()
        try:
            proc = subprocess.run(cmd, cwd=rootdir, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, errors="replace",
                                  timeout=timeout + 60, check=False)
            output, rc = proc.stdout, proc.returncode
        except subprocess.TimeoutExpired as exc:
            out = exc.stdout
            output = out.decode(errors="replace") if isinstance(out, bytes) else (out or "")
            rc = 124
        counts.seconds = time.monotonic() - t0
        totals = _junit_counts(junit)
        junit.unlink(missing_ok=True)
        self.add_report_section("call", "inner pytest under UML", output)
        if totals is not None:
            counts.failed = totals["failures"]
            counts.errors = totals["errors"]
            counts.skipped = totals["skipped"]
            counts.passed = totals["tests"] - counts.failed - counts.errors - counts.skipped
        summary = counts.line
        if rc != 0 or totals is None or counts.passed == 0:
            why = f"inner run exited {rc}" + ("" if totals else ", no JUnit report")
            if rc == 5 or (totals is not None and totals["tests"] == 0):
                why += ", no vcan test ran"
            raise UmlRunFailed(f"{summary}: {why}", output)

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException],
                     style: Any = None) -> str:
        if isinstance(excinfo.value, UmlRunFailed):
            return f"{excinfo.value.summary}\n--- inner output ---\n{excinfo.value.output}"
        return str(super().repr_failure(excinfo, style=style))

    def reportinfo(self) -> tuple[Path, int | None, str]:
        return Path(__file__), None, SYNTHETIC_NAME


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(session: pytest.Session, config: pytest.Config,
                                  items: list[pytest.Item]) -> None:
    """Replace the vcan tests by the synthetic UML test where no vcan interface exists."""
    vcan_items = [i for i in items if i.get_closest_marker(MARK) is not None]
    if not vcan_items:
        return
    if in_uml() or vcan_available():
        config.stash[_counts_key] = VcanCounts(where="UML guest" if in_uml() else "host vcan")
        return
    config.hook.pytest_deselected(items=vcan_items)
    keep = [i for i in items if i.get_closest_marker(MARK) is None]
    synthetic = UmlVcanItem.from_parent(session, name=SYNTHETIC_NAME, nodeid=SYNTHETIC_NAME,
                                        nodeids=[i.nodeid for i in vcan_items])
    if config.pluginmanager.hasplugin("timeout"):
        synthetic.add_marker(pytest.mark.timeout(uml_timeout_s() + 120))
    # First: under pytest-xdist one worker boots UML while the other runs the rest.
    items[:] = [synthetic, *keep]


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Count outcomes of vcan tests that run in this process (or, under pytest-xdist, take
    the synthetic test's counts from its report)."""
    global _reported_counts
    if report.nodeid == SYNTHETIC_NAME:
        for name, value in report.user_properties:
            if name == COUNTS_PROPERTY and isinstance(value, dict):
                _reported_counts = VcanCounts(**value)
        return
    if MARK not in report.keywords:
        return
    counts = _session_counts
    if counts is None:
        return
    if report.when == "call" or (report.when == "setup" and not report.passed):
        if report.passed:
            counts.passed += 1
        elif report.skipped:
            counts.skipped += 1
        elif report.when == "call":
            counts.failed += 1
        else:
            counts.errors += 1
    elif report.when == "teardown" and report.failed:
        counts.errors += 1
    counts.seconds += report.duration


_session_counts: VcanCounts | None = None
_reported_counts: VcanCounts | None = None


def pytest_collection_finish(session: pytest.Session) -> None:
    global _session_counts
    _session_counts = session.config.stash.get(_counts_key, None)


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    """Print the vcan counts (inner UML run or this run) and write them for CI."""
    counts = config.stash.get(_counts_key, None) or _reported_counts
    if counts is None:
        return
    terminalreporter.write_line(counts.line)
    out = os.environ.get("SUPERVISOR_VCAN_REPORT")
    if out:
        Path(out).write_text(json.dumps({**asdict(counts), "line": counts.line}) + "\n")
