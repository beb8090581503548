"""Where the replayed decisions are not the recorded ones: intervals, both rules named.

Per tick the replayed ``SUP_Command`` values are compared with the recorded ones (every
tick), and the decision fields of the replayed tick (state, active module, mode, leader,
role) with the recorded ``SUP_Status`` (its heartbeat ticks). Values are compared exactly,
as the frames carry them (both went through the same encoding), without alive counter and
CRC. Consecutive differing ticks with the same pair of rules form one interval.

The aircraft's frames carry no rule name. When the changed rules run beside the rules that
flew (``supervisor replay --rules``), the recorded side is named by the flown rules' replay
where it reproduces the record at that tick (and so are the recorded mode and module);
otherwise the rule is ``?`` and mode and module are the last recorded heartbeat's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from supervisor.app import NO_LEADER
from supervisor.io.codes import shipped_codes
from supervisor.model import SupState
from supervisor.replay.plan import Recorded, TickPlan
from supervisor.replay.runner import DECISION_STATUS, Replayed

_MODE_NAMES = shipped_codes().mode_names
_MODULE_NAMES = shipped_codes().module_names
_ROLE_NAMES = {v: k for k, v in shipped_codes().role.items()}
UNKNOWN_RULE = "?"


@dataclass(frozen=True, slots=True)
class DiffInterval:
    """Ticks ``start``..``end`` (s, log time) where the replay differs from the record."""

    start: float
    end: float
    ticks: int
    fields: tuple[str, ...]
    recorded_mode: str
    recorded_module: str
    recorded_rule: str
    replayed_mode: str
    replayed_module: str
    replayed_rule: str
    recorded_command: dict[str, float]
    replayed_command: dict[str, float]


def differing_fields(rec: Recorded, rep: Replayed) -> list[str]:
    """The fields in which one replayed tick differs from its record (``FRAME.Signal``)."""
    out: list[str] = []
    if rec.command is not None:
        out.extend(f"SUP_Command.{k}" for k, v in rec.command.items()
                   if rep.command.get(k) != v)
    if rec.status is not None:
        out.extend(f"SUP_Status.{k}" for k in DECISION_STATUS
                   if rec.status.get(k) != rep.status.get(k))
    return out


def status_text(status: dict[str, float] | None) -> tuple[str, str]:
    """(mode, module) names of a recorded ``SUP_Status`` (``?`` before the first one)."""
    if status is None:
        return UNKNOWN_RULE, UNKNOWN_RULE
    return (_MODE_NAMES.get(int(status["FormationMode"]), UNKNOWN_RULE),
            _MODULE_NAMES.get(int(status["ActiveModule"]), UNKNOWN_RULE))


def describe_status(status: dict[str, float]) -> str:
    """A ``SUP_Status``'s decision fields in words."""
    leader = int(status["LeaderId"])
    state = int(status["SupState"])
    names = {int(s): s.name.lower() for s in SupState}
    return (f"state {names.get(state, str(state))}, "
            f"module {_MODULE_NAMES.get(int(status['ActiveModule']), '?')}, "
            f"mode {_MODE_NAMES.get(int(status['FormationMode']), '?')}, "
            f"leader {'none' if leader == NO_LEADER else leader}, "
            f"role {_ROLE_NAMES.get(int(status['Role']), '?')}")


@dataclass(frozen=True, slots=True)
class _Row:
    k: int
    t: float
    fields: list[str]
    recorded_rule: str
    recorded_mode: str
    recorded_module: str
    recorded: Recorded
    replayed: Replayed


def diff(ticks: Sequence[TickPlan], replayed: Sequence[Replayed],
         flown: Sequence[Replayed] | None = None) -> list[DiffInterval]:
    """The intervals where ``replayed`` differs from the record in ``ticks`` (see the module
    docstring); ``flown``, the replay of the rules that flew, names the recorded rule."""
    rows: list[_Row] = []
    last_status: dict[str, float] | None = None
    for k, (tp, rep) in enumerate(zip(ticks, replayed, strict=True)):
        rec = tp.recorded
        if rec.status is not None:
            last_status = rec.status
        fields = differing_fields(rec, rep)
        if fields:
            rec_rule = UNKNOWN_RULE
            mode, module = status_text(last_status)
            if flown is not None and not differing_fields(rec, flown[k]):
                # the flown rules reproduce this tick: their decision is the recorded one
                rec_rule, mode, module = flown[k].rule, flown[k].mode, flown[k].module
            rows.append(_Row(k, tp.t, fields, rec_rule, mode, module, rec, rep))
    out: list[DiffInterval] = []
    start = 0
    for i in range(1, len(rows) + 1):
        if i < len(rows) and rows[i].k == rows[i - 1].k + 1 and \
                rows[i].recorded_rule == rows[start].recorded_rule and \
                rows[i].recorded_mode == rows[start].recorded_mode and \
                rows[i].replayed.rule == rows[start].replayed.rule:
            continue
        group = rows[start:i]
        first = group[0]
        out.append(DiffInterval(
            start=first.t, end=group[-1].t, ticks=len(group),
            fields=tuple(sorted({f for r in group for f in r.fields})),
            recorded_mode=first.recorded_mode, recorded_module=first.recorded_module,
            recorded_rule=first.recorded_rule,
            replayed_mode=first.replayed.mode, replayed_module=first.replayed.module,
            replayed_rule=first.replayed.rule,
            recorded_command=dict(first.recorded.command or {}),
            replayed_command=dict(first.replayed.command)))
        start = i
    return out
