"""One replay from files: config and log loaded and checked, the lanes run, the diff made.

Everything that can be wrong with the input (config, log, rules, formation) is found here,
before any file is written: the caller writes only a finished replay.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from supervisor.app import make_contract
from supervisor.config import Config, load_config
from supervisor.io.replay import read_log
from supervisor.replay.diff import DiffInterval, diff
from supervisor.replay.plan import LogPlan, plan_replay
from supervisor.replay.runner import LaneResult, flown_rules, replay
from supervisor.rules.engine import RulesPath


@dataclass(frozen=True, slots=True)
class ReplaySession:
    """A finished replay: ``candidate`` ran the rules asked for, ``flown`` the config's
    (None when they are the same rules: the candidate is then the flown replay)."""

    config: Config
    plan: LogPlan
    candidate: LaneResult
    flown: LaneResult | None
    intervals: list[DiffInterval]
    wall_s: float

    @property
    def rules_changed(self) -> bool:
        """Whether the replay ran rules other than the ones that flew."""
        return self.flown is not None


def _same_rules(a: RulesPath, b: RulesPath) -> bool:
    def norm(r: RulesPath) -> list[Path]:
        return [Path(p).resolve() for p in ([r] if isinstance(r, str | Path) else r)]
    return norm(a) == norm(b)


def run_session(log: Path, config_path: Path, rules: Sequence[Path] | None = None, *,
                coverage: bool = False, capture_at: float | None = None,
                stop_after_capture: bool = False) -> ReplaySession:
    """Replay ``log`` with the config at ``config_path`` and ``rules`` (default: the
    config's). Raises the supervisor's errors (``ConfigError``, ``LogError``, ``RuleError``)
    with the file, and line where known, in the message."""
    t0 = time.perf_counter()
    config = load_config(config_path)
    frames = read_log(log)
    plan = plan_replay(log, frames, make_contract(config), aircraft_id=config.aircraft_id,
                       aircraft_name=config.name, loop_hz=config.loop_hz)
    flown_path = flown_rules(config)
    asked: RulesPath = (rules[0] if len(rules) == 1 else list(rules)) if rules else flown_path
    lanes: list[RulesPath] = [asked]
    changed = not _same_rules(asked, flown_path) and plan.has_record
    if changed:
        lanes.append(flown_path)
    results = replay(plan, config, lanes, coverage=coverage, capture_at=capture_at,
                     stop_after_capture=stop_after_capture)
    candidate = results[0]
    flown = results[1] if changed else None
    intervals: list[DiffInterval] = []
    if plan.has_record and not stop_after_capture:
        intervals = diff(plan.ticks, candidate.ticks,
                         flown.ticks if flown is not None else None)
    return ReplaySession(config, plan, candidate, flown, intervals,
                         time.perf_counter() - t0)
