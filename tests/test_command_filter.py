"""supervisor.command_filter: each operator command acts once, a restarted ground station is
heard, a replay is refused, every refusal is logged once with its reason (issue 11)."""

from __future__ import annotations

import logging

import pytest

from supervisor.command_filter import CommandFilter, seq_after
from supervisor.rules.facts import OperatorCommand as Op


def test_serial_arithmetic() -> None:
    assert seq_after(2, 1) and not seq_after(1, 2) and not seq_after(5, 5)
    assert seq_after(0, 65_535) and seq_after(10, 65_530) and not seq_after(65_530, 10)


def test_retransmissions_act_once_silently(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="supervisor.operator")
    f = CommandFilter()
    assert f.check(Op(1, "agent-on"), 0.0) == "accept"
    assert f.check(Op(1, "agent-on"), 0.05) == "retransmission"
    assert f.check(Op(1, "agent-on"), 0.1) == "retransmission"
    assert f.check(Op(2, "return-home"), 0.2) == "accept"
    assert caplog.records == []


def test_a_replay_is_refused_and_logged_once(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO, logger="supervisor.operator")
    f = CommandFilter()
    f.check(Op(7, "agent-on"), 0.0)
    f.check(Op(8, "return-home"), 1.0)
    for t in (10.0, 10.1, 11.0, 30.0):
        assert f.check(Op(7, "agent-on"), t) == "replay"
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "refused as a replay" in lines[0]
    assert "accepted 10 s ago" in lines[0] and "last accepted is seq 8" in lines[0]
    assert f.counts["replays"] == 4


def test_a_restarted_ground_station_is_heard(caplog: pytest.LogCaptureFixture) -> None:
    """The issue's case: the station restarts its numbering; its agent-off is not ignored."""
    caplog.set_level(logging.INFO, logger="supervisor.operator")
    f = CommandFilter()
    for seq in range(1, 41):
        f.check(Op(seq, "change-formation", seq % 4), float(seq))
    assert f.check(Op(1, "agent-off"), 45.0) == "accept"  # seq 1 again, another command
    assert f.check(Op(2, "agent-on"), 46.0) == "accept"  # and on it goes, in order
    assert any("restarted its numbering" in r.getMessage() for r in caplog.records)
    assert f.counts["restarts"] == 1


def test_agent_off_is_honoured_even_as_a_replay_but_moves_nothing() -> None:
    f = CommandFilter()
    f.check(Op(1, "agent-off"), 0.0)
    f.check(Op(2, "agent-on"), 5.0)
    assert f.check(Op(1, "agent-off"), 20.0) == "accept"  # it only releases control
    assert f.check(Op(2, "agent-on"), 21.0) == "replay"  # the replayed agent-on behind it
    assert f.check(Op(3, "agent-on"), 22.0) == "accept"  # the operator sends it again


def test_commands_are_forgotten_after_the_window() -> None:
    f = CommandFilter(replay_window_s=60.0)
    f.check(Op(3, "return-home"), 0.0)
    f.check(Op(4, "resume"), 1.0)
    assert f.check(Op(3, "return-home"), 30.0) == "replay"
    assert f.check(Op(3, "return-home"), 62.0) == "accept"


def test_bad_windows_are_refused() -> None:
    with pytest.raises(ValueError, match="retransmit_s"):
        CommandFilter(retransmit_s=0.0)
    with pytest.raises(ValueError, match="retransmit_s"):
        CommandFilter(retransmit_s=5.0, replay_window_s=1.0)
