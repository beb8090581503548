"""The files of a replay: the decision timeline, the diff, the rule coverage (CSV).

* ``timeline.csv``: one row per tick: time (s, the log's clock), mode, module, rule,
  priority, reason, the supervisor state, role and leader, and the commanded targets as the
  autopilot got them (``in_control``, heading in degrees, altitude in m, speed in m/s;
  empty where the command holds no target);
* ``diff.csv``: one row per interval where the replayed decision differs from the recorded
  one (:mod:`supervisor.replay.diff`), both rules named, the differing fields, and both
  commands at the interval's start;
* ``coverage.csv``: per loaded rule, how many times it fired in the replay.
"""

from __future__ import annotations

import csv
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from supervisor.replay.diff import DiffInterval
from supervisor.replay.runner import Replayed

TIMELINE_FILE = "timeline.csv"
DIFF_FILE = "diff.csv"
COVERAGE_FILE = "coverage.csv"

TIMELINE_COLUMNS = ("t_s", "mode", "module", "rule", "priority", "reason", "fallback", "state",
                    "role", "leader_id", "in_control", "heading_deg", "altitude_m",
                    "speed_mps")
DIFF_COLUMNS = ("start_s", "end_s", "ticks", "recorded_rule", "replayed_rule",
                "recorded_mode", "replayed_mode", "recorded_module", "replayed_module",
                "fields", "recorded_targets", "replayed_targets")


def targets(command: dict[str, float]) -> tuple[str, str, str, str]:
    """A ``SUP_Command``'s (in_control, heading, altitude, speed) as CSV cells: a target the
    command does not hold is empty."""
    if not command:
        return "", "", "", ""
    held = bool(command.get("InControl"))

    def cell(hold: str, value: str) -> str:
        return f"{command[value]:g}" if held and command.get(hold) else ""

    return ("1" if held else "0", cell("HoldHeading", "TargetHeading"),
            cell("HoldAltitude", "TargetAltitude"), cell("HoldSpeed", "TargetSpeed"))


def targets_text(command: dict[str, float]) -> str:
    """A command in words: ``release`` or ``hdg 45 alt 300 spd 20``."""
    ic, h, a, v = targets(command)
    if ic != "1":
        return "release" if ic == "0" else ""
    return " ".join(f"{k} {x}" for k, x in (("hdg", h), ("alt", a), ("spd", v)) if x)


def write_timeline(path: Path, ticks: Sequence[Replayed]) -> None:
    """``timeline.csv`` (see the module docstring)."""
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(TIMELINE_COLUMNS)
        for r in ticks:
            w.writerow([f"{r.t:.6f}", r.mode, r.module, r.rule, r.priority, r.reason,
                        int(r.fallback), r.state, r.role,
                        "" if r.leader_id is None else r.leader_id, *targets(r.command)])


def write_diff(path: Path, intervals: Sequence[DiffInterval]) -> None:
    """``diff.csv`` (see the module docstring)."""
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(DIFF_COLUMNS)
        for d in intervals:
            w.writerow([f"{d.start:.6f}", f"{d.end:.6f}", d.ticks, d.recorded_rule,
                        d.replayed_rule, d.recorded_mode, d.replayed_mode, d.recorded_module,
                        d.replayed_module, " ".join(d.fields), targets_text(d.recorded_command),
                        targets_text(d.replayed_command)])


def write_coverage(path: Path, rules: Sequence[str], counts: Counter[str]) -> None:
    """``coverage.csv``: rule, fires (0: not reached in this replay)."""
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(("rule", "fires"))
        for name in rules:
            w.writerow((name, counts[name]))
