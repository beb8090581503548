"""Why the rules decided what they did in one tick: inputs, every claim, the winner and why.

From a :class:`~supervisor.rules.engine.TickSnapshot` (the engine's facts after one run,
before the host's clean-up): the input facts the supervisor wrote, the rules' own state
facts, every ``claim`` with the rule that asserted it (its ``source``: by the rules'
convention the asserting rule's name), and why the winner won: stock ``select-decision``
takes the highest priority, and among equal priorities the source that sorts first
(``str-compare``). The snapshot is taken from a rule test case's step
(:func:`explain_case`) or from one instant of a replay (``supervisor rules explain
--replay``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from supervisor.errors import RuleError
from supervisor.rules.engine import RuleEngine, RulesPath, TickSnapshot
from supervisor.rules.facts import INPUT_TEMPLATES, OUTPUT_TEMPLATES, STATE_TEMPLATES

#: Claim slots shown for each claim, besides priority and source.
_CLAIM_SLOTS = ("module", "mode", "in-control", "action", "w-formation",
                "w-collision-avoidance", "w-navigation", "heading", "altitude", "speed",
                "reason")


@dataclass(frozen=True, slots=True)
class Claim:
    """One rule's bid: ``source`` (the rule), ``priority`` and its other slots."""

    source: str
    priority: int
    slots: dict[str, Any]


@dataclass(frozen=True, slots=True)
class Explanation:
    """One tick's decision explained (see the module docstring)."""

    where: str
    now: float
    inputs: list[tuple[str, dict[str, Any]]]
    state: list[tuple[str, dict[str, Any]]]
    claims: list[Claim]
    winner: str
    why: str
    fired: list[str]
    decision: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``--json``."""
        return {
            "where": self.where, "now": self.now,
            "inputs": [{"template": t, "slots": s} for t, s in self.inputs],
            "state": [{"template": t, "slots": s} for t, s in self.state],
            "claims": [{"source": c.source, "priority": c.priority, **c.slots,
                        "won": c.source == self.winner} for c in self.claims],
            "winner": self.winner, "why": self.why, "fired": self.fired,
            "decision": self.decision,
        }

    def to_json(self) -> str:
        """``to_dict`` as indented JSON."""
        return json.dumps(self.to_dict(), indent=2, sort_keys=False)

    def text(self) -> str:
        """Plain text for people."""
        out = [f"{self.where} (t = {self.now:g} s)", "", "input facts:"]
        out.extend(f"  {_fact_text(t, s)}" for t, s in self.inputs)
        out.append("rule state:")
        out.extend(f"  {_fact_text(t, s)}" for t, s in self.state)
        out.append(f"claims ({len(self.claims)}), highest priority first:")
        for c in self.claims:
            mark = "WINS" if c.source == self.winner else "    "
            out.append(f"  {mark} {c.priority:>5}  {c.source}: module {c.slots.get('module')}, "
                       f"mode {c.slots.get('mode')}, in-control {c.slots.get('in-control')}, "
                       f"action {c.slots.get('action')}: {c.slots.get('reason')}")
        out.append(f"decision: {self.winner}: {self.why}")
        if self.fired:
            out.append(f"rules fired this tick, in order: {', '.join(self.fired)}")
        return "\n".join(out)


def _fact_text(template: str, slots: dict[str, Any]) -> str:
    def value(v: Any) -> str:
        if isinstance(v, list):
            return " ".join(value(x) for x in v)
        if isinstance(v, float):
            return f"{v:.6g}"
        return str(v)
    return f"({template} " + " ".join(f"({k} {value(v)})" for k, v in slots.items()) + ")"


def explain(snapshot: TickSnapshot, where: str) -> Explanation:
    """The explanation of the tick in ``snapshot`` (``where`` says which tick it is)."""
    inputs = [(t, s) for t, s in snapshot.facts if t in INPUT_TEMPLATES]
    state = [(t, s) for t, s in snapshot.facts
             if t in STATE_TEMPLATES or t not in (*INPUT_TEMPLATES, *OUTPUT_TEMPLATES)]
    claims = sorted((Claim(str(s["source"]), int(s["priority"]),
                           {k: s[k] for k in _CLAIM_SLOTS if k in s})
                     for t, s in snapshot.facts if t == "claim"),
                    key=lambda c: (-c.priority, c.source))
    d = snapshot.decision
    decision = {"rule": d.rule, "priority": d.priority, "module": d.module.value,
                "mode": d.mode.value, "in_control": d.in_control, "action": d.action,
                "reason": d.reason, "fallback": d.fallback,
                "new_leader_id": d.new_leader_id, "formation_index": d.formation_index}
    return Explanation(where, snapshot.now, inputs, state, claims, d.rule,
                       _why(claims, d.rule, d.priority, d.fallback, d.reason),
                       list(snapshot.fired), decision)


def _why(claims: Sequence[Claim], rule: str, priority: int, fallback: bool,
         reason: str) -> str:
    if fallback:
        return f"the rules failed this tick, the host's safe default decided: {reason}"
    if not claims:
        return "no claim was asserted"
    top = claims[0]
    if top.source != rule:
        return (f"not the highest-priority claim ({top.source} at {top.priority}): "
                "select-decision is not the stock one")
    tied = [c.source for c in claims[1:] if c.priority == top.priority]
    lower = [c for c in claims if c.priority < top.priority]
    if tied:
        return (f"priority {priority}, tied with {', '.join(tied)}: select-decision takes "
                f"the source that sorts first ({rule})")
    if lower:
        nxt = lower[0]
        return (f"highest priority {priority}; next {nxt.source} at {nxt.priority}")
    return f"the only claim (priority {priority})"


def explain_case(rules: RulesPath, case_file: Path, name: str, step: int | None = None, *,
                 allow_override: bool = False) -> Explanation:
    """Run the case called ``name`` in ``case_file`` up to its step ``step`` (1-based;
    default: the last) on a fresh engine, and explain that step's tick. ``RuleError`` for
    a case or step that does not exist."""
    from supervisor.rules.authoring import case_steps, read_cases

    cases = read_cases(case_file)
    found = [(line, c) for line, c in cases if str(c.get("name", "")) == name]
    if not found:
        names = ", ".join(repr(str(c.get("name", ""))) for _, c in cases)
        raise RuleError(f"{case_file}: no case named {name!r} (cases: {names})")
    line, case = found[0]
    steps = case_steps(case)
    k = len(steps) if step is None else step
    if not 1 <= k <= len(steps):
        raise RuleError(f"{case_file}:{line}: case {name!r} has {len(steps)} step(s), "
                        f"not {k}")
    with RuleEngine(rules, run_limit=int(case.get("run_limit", 1000)),
                    allow_override=allow_override) as engine:
        snapshot = None
        for i, (_, inp) in enumerate(steps[:k], 1):
            if i == k:
                engine.capture_next_tick()
            engine.tick(inp)
            snapshot = engine.last_snapshot if i == k else None
        assert snapshot is not None
    label = f"step {k} of " if len(steps) > 1 else ""
    return explain(snapshot, f"{case_file}:{line}: {label}case {name!r}")
