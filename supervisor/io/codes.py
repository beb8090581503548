"""The numeric codes of the heartbeat and the operator's commands, read from the DBC.

``SUP_Status`` carries the supervisor's state, active module, formation mode and role, and
``GND_OperatorCommand`` the operator's command, as numbers whose meaning is the DBC's value
tables (``VAL_``). They are read from the contract in use, not copied: each Python name
(``Module.FORMATION``, ``Mode.MAINTAIN``, ``SupState.FAILSAFE``, role ``"follower"``,
command ``"agent-off"``) must have its entry there (upper case, ``-`` as ``_``), or loading
fails with a :class:`ContractError` naming the frame and signal: a DBC and a supervisor that
disagree never fly together.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache

from supervisor.errors import ContractError
from supervisor.io.contract import Contract
from supervisor.model import Mode, Module, SupState

ROLES = ("none", "leader", "follower")
#: The operator commands the rules know (``rules/README.md``); the DBC's ``NONE`` is no
#: command.
OPERATOR_COMMANDS = ("agent-on", "agent-off", "return-home", "change-formation",
                     "change-leader", "resume", "loiter-here")


@dataclass(frozen=True)
class StatusCodes:
    """Name <-> code for ``SUP_Status`` and ``GND_OperatorCommand``."""

    module: Mapping[Module, int]
    mode: Mapping[Mode, int]
    role: Mapping[str, int]
    state: Mapping[SupState, int]
    operator: Mapping[int, str]  # code -> command name

    @property
    def module_names(self) -> dict[int, str]:
        """Code -> module name (``"formation"``), for decoding a heartbeat."""
        return {c: m.value for m, c in self.module.items()}

    @property
    def mode_names(self) -> dict[int, str]:
        """Code -> mode name (``"maintain"``), for decoding a heartbeat."""
        return {c: m.value for m, c in self.mode.items()}


def _table(contract: Contract, frame: str, signal: str) -> dict[str, int]:
    try:
        choices: Mapping[int, object] = (
            contract.by_name[frame].get_signal_by_name(signal).choices or {})
    except KeyError as exc:
        raise ContractError(f"{frame}.{signal}: not in the DBC {contract.path}") from exc
    return {str(name): int(code) for code, name in choices.items()}


def _codes(table: dict[str, int], names: Iterable[str], where: str) -> dict[str, int]:
    out = {}
    for name in names:
        key = name.upper().replace("-", "_")
        if key not in table:
            raise ContractError(f"{where}: the DBC's value table has no {key} (for {name!r}; "
                                f"it has {', '.join(sorted(table))})")
        out[name] = table[key]
    return out


def status_codes(contract: Contract) -> StatusCodes:
    """The code tables of ``contract``'s DBC; ``ContractError`` where one is missing."""
    mod = _codes(_table(contract, "SUP_Status", "ActiveModule"), [m.value for m in Module],
                 "SUP_Status.ActiveModule")
    mode = _codes(_table(contract, "SUP_Status", "FormationMode"), [m.value for m in Mode],
                  "SUP_Status.FormationMode")
    role = _codes(_table(contract, "SUP_Status", "Role"), ROLES, "SUP_Status.Role")
    state = _codes(_table(contract, "SUP_Status", "SupState"), [s.name for s in SupState],
                   "SUP_Status.SupState")
    for s in SupState:
        if state[s.name] != int(s):
            raise ContractError(f"SUP_Status.SupState: the DBC codes {s.name} as "
                                f"{state[s.name]}, the supervisor as {int(s)}")
    ops = _codes(_table(contract, "GND_OperatorCommand", "Command"), OPERATOR_COMMANDS,
                 "GND_OperatorCommand.Command")
    return StatusCodes(module={m: mod[m.value] for m in Module},
                       mode={m: mode[m.value] for m in Mode}, role=role,
                       state={s: state[s.name] for s in SupState},
                       operator={code: name for name, code in ops.items()})


@lru_cache(maxsize=1)
def shipped_codes() -> StatusCodes:
    """The code tables of the shipped DBC (tests, tools)."""
    return status_codes(Contract.load())
