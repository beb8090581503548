"""journald-friendly log lines and rate limiting."""

from __future__ import annotations

import io
import logging
from collections.abc import Iterator

import pytest

from supervisor.errors import ConfigError
from supervisor.logs import (
    RateLimitedLogger,
    log_once,
    reset_log_once,
    setup_logging,
    syslog_priority,
    under_systemd,
)


@pytest.fixture
def restore_root() -> Iterator[None]:
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)


def test_priorities() -> None:
    assert [syslog_priority(x) for x in (10, 20, 30, 40, 50)] == [7, 6, 4, 3, 2]
    assert syslog_priority(25) == 6 and syslog_priority(5) == 7 and syslog_priority(60) == 2


def test_under_systemd() -> None:
    assert under_systemd({"JOURNAL_STREAM": "8:1234"})
    assert under_systemd({"INVOCATION_ID": "abc"})
    assert not under_systemd({"TERM": "xterm"})


def test_syslog_prefixed_lines(restore_root: None) -> None:
    out = io.StringIO()
    setup_logging("debug", syslog_prefix=True, stream=out, crash_tracebacks=False)
    log = logging.getLogger("supervisor.io")
    log.debug("d")
    log.info("i")
    log.warning("w %d", 3)
    log.error("two\nlines")
    log.critical("c")
    assert out.getvalue().splitlines() == [
        "<7>supervisor.io: d", "<6>supervisor.io: i", "<4>supervisor.io: w 3",
        "<3>supervisor.io: two", "<3>lines", "<2>supervisor.io: c",
    ]


def test_auto_prefix_and_no_duplicate_handlers(restore_root: None) -> None:
    out = io.StringIO()
    setup_logging("info", stream=out, environ={"INVOCATION_ID": "x"}, crash_tracebacks=False)
    setup_logging("info", stream=out, environ={"INVOCATION_ID": "x"}, crash_tracebacks=False)
    logging.getLogger("a").warning("once")
    assert out.getvalue() == "<4>a: once\n"
    term = io.StringIO()
    setup_logging("warning", stream=term, environ={}, crash_tracebacks=False)
    logging.getLogger("a").info("hidden")
    logging.getLogger("a").warning("shown")
    line = term.getvalue()
    assert "WARNING a: shown" in line and not line.startswith("<") and "hidden" not in line


def test_bad_level() -> None:
    with pytest.raises(ConfigError, match="unknown log level 'loud'"):
        setup_logging("loud")


def test_rate_limited_logger(caplog: pytest.LogCaptureFixture) -> None:
    lim = RateLimitedLogger(logging.getLogger("t.rl"), interval_s=1.0)
    with caplog.at_level(logging.WARNING, logger="t.rl"):
        written = [lim.warning("stale", "telemetry stale", now=k * 0.02) for k in range(100)]
        lim.warning("other", "different key", now=0.5)
    # 100 ticks over 2 s: lines at 0, 1.0 (after 49 suppressed), 2.0 never reached (1.98)
    assert sum(written) == 2
    msgs = [r.getMessage() for r in caplog.records]
    assert msgs[0] == "telemetry stale"
    assert msgs[1] == "telemetry stale (49 similar suppressed in the last 1 s)"
    assert msgs[2] == "different key"
    assert lim.suppressed() == {"stale": 49}
    with caplog.at_level(logging.INFO, logger="t.rl"):
        assert lim.flush() == 49
    assert "stale: 49 more similar messages suppressed" in caplog.records[-1].getMessage()
    assert lim.suppressed() == {}


def test_log_once(caplog: pytest.LogCaptureFixture) -> None:
    reset_log_once()
    log = logging.getLogger("t.once")
    with caplog.at_level(logging.INFO, logger="t.once"):
        assert log_once(log, "k", logging.INFO, "hello %s", "x", now=0.0)
        assert not log_once(log, "k", logging.INFO, "hello %s", "x", now=5.0)
        assert log_once(log, "k", logging.INFO, "hello %s", "x", now=10.0)
    assert [r.getMessage() for r in caplog.records] == [
        "hello x", "hello x (1 similar suppressed in the last 10 s)"]
    reset_log_once()
