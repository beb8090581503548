"""Run the supervisor lock-step over a log's ticks, on the log's clock.

The very ``Supervisor`` of ``supervisor run`` and the bench, on an ``IOManager`` whose bus is
a :class:`~supervisor.io.replay.ReplayBus` and whose clock is the log's: at each tick the
frames logged before it are received (each stamped with its recorded time), then
``Supervisor.tick`` runs at the tick's recorded time. Nothing reads the wall clock, so a
replay is as deterministic as the bench: a bench log replayed with the rules and config
that flew gives the same decisions, frame for frame.

Several *lanes* can run over the same ticks: ``supervisor replay --rules`` runs the changed
rules and, beside them, the rules that flew, so the diff can name the rule behind what the
aircraft actually did (its frames carry no rule name).
"""

from __future__ import annotations

import bisect
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from supervisor.app import Supervisor, make_contract, rules_dir
from supervisor.config import Config
from supervisor.io.bus import BusConfig
from supervisor.io.contract import Contract
from supervisor.io.manager import IOManager
from supervisor.io.replay import ReplayBus
from supervisor.replay.plan import E2E_SIGNALS, LogPlan
from supervisor.rules.engine import RuleEngine, RulesPath, TickSnapshot

#: SUP_Status signals that are decisions (the Fault* signals and AircraftId are not).
DECISION_STATUS = ("SupState", "ActiveModule", "FormationMode", "LeaderId", "Role")


@dataclass(frozen=True, slots=True)
class Replayed:
    """What the replayed supervisor decided at one tick."""

    t: float
    mode: str
    module: str
    rule: str
    priority: int
    reason: str
    fallback: bool
    state: str
    role: str
    leader_id: int | None
    command: dict[str, float]
    status: dict[str, float]


@dataclass(slots=True)
class LaneResult:
    """One lane's replay: a :class:`Replayed` per tick, and rule coverage."""

    rules: RulesPath
    ticks: list[Replayed] = field(default_factory=list)
    rule_names: list[str] = field(default_factory=list)
    fire_counts: Counter[str] = field(default_factory=Counter)
    snapshot: TickSnapshot | None = None
    counters: dict[str, int] = field(default_factory=dict)


class _Lane:
    """One supervisor over the log: its own replay bus, IO manager and rule engine."""

    def __init__(self, plan: LogPlan, config: Config, rules: RulesPath, coverage: bool
                 ) -> None:
        self.bus = ReplayBus(plan.inputs, channel=str(plan.path))
        self.contract = make_contract(config)
        self.io = IOManager(self.contract, BusConfig("replay", str(plan.path)),
                            clock=self.bus.clock, threaded=False, bus=self.bus)
        self.engine: RuleEngine | None = None
        self.sup: Supervisor | None = None
        try:
            self.io.start()
            self.engine = RuleEngine(rules)
            self.sup = Supervisor(config, self.io, engine=self.engine)
        except BaseException:
            self.close()
            raise
        self.result = LaneResult(rules, rule_names=self.engine.rule_names)
        self.drain = self.engine.watch_firings() if coverage else None
        self._command_id = self.contract.frame_id("SUP_Command")

    def tick(self, t: float, upto: int, capture: bool) -> None:
        assert self.sup is not None and self.engine is not None
        bus = self.bus
        bus.release(upto)
        self.io.poll()
        bus.set_time(t)
        if capture:
            self.engine.capture_next_tick()
        r = self.sup.tick(t)
        command: dict[str, float] = {}
        for msg in bus.sent:
            if msg.arbitration_id == self._command_id:
                command = _values(self.contract, msg.arbitration_id, bytes(msg.data))
        bus.sent.clear()
        d = r.decision
        status = self.sup.status_values(r)
        self.result.ticks.append(Replayed(
            t=t, mode=r.mode.value, module=r.module.value,
            rule=d.rule if d is not None else "", priority=d.priority if d is not None else 0,
            reason=d.reason if d is not None else "", fallback=bool(d and d.fallback),
            state=r.state.name.lower(), role=self.sup.role, leader_id=self.sup.leader_id,
            command=command, status={k: float(status[k]) for k in DECISION_STATUS}))
        if self.drain is not None:
            self.result.fire_counts.update(self.drain())
        if capture:
            self.result.snapshot = self.engine.last_snapshot

    def close(self) -> None:
        if self.sup is not None:
            self.result.counters = {**self.io.counters, **self.sup.counters}
            self.sup.shutdown()
        elif self.engine is not None:
            self.engine.shutdown()
        self.io.shutdown()
        self.bus.shutdown()


def _values(contract: Contract, frame_id: int, data: bytes) -> dict[str, float]:
    values = contract.specs[frame_id].message.decode(data, decode_choices=False, scaling=True)
    return {k: float(v) for k, v in values.items()  # type: ignore[union-attr, arg-type]
            if k not in E2E_SIGNALS}


def tick_index_at(plan: LogPlan, t: float) -> int:
    """The tick at time ``t``: the last one at or before it (the first if ``t`` is earlier)."""
    times = [tp.t for tp in plan.ticks]
    return max(0, bisect.bisect_right(times, t + 1e-9) - 1)


def replay(plan: LogPlan, config: Config, lanes: Sequence[RulesPath], *,
           coverage: bool = False, capture_at: float | None = None,
           stop_after_capture: bool = False) -> list[LaneResult]:
    """Replay ``plan`` once per rules of ``lanes`` (in lock step); one result per lane.

    ``coverage`` counts rule firings; ``capture_at`` (s) keeps a snapshot of the rules at
    the tick at that time (:func:`tick_index_at`), for ``rules explain``; with
    ``stop_after_capture`` the replay ends there. Raises ``RuleError`` for rules that do
    not check and ``ConfigError`` for a formation or mission that does not load.
    """
    runners: list[_Lane] = []
    capture = tick_index_at(plan, capture_at) if capture_at is not None else -1
    try:
        for rules in lanes:
            runners.append(_Lane(plan, config, rules, coverage))
        for k, tp in enumerate(plan.ticks):
            for lane in runners:
                lane.tick(tp.t, tp.upto, k == capture)
            if stop_after_capture and k == capture:
                break
    finally:
        for lane in runners:
            lane.close()
    return [lane.result for lane in runners]


def flown_rules(config: Config) -> Path:
    """The rules the config flies with (its ``rules.dir``, else the shipped ones)."""
    return rules_dir(config)
