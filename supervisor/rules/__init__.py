"""The CLIPS rule engine that arbitrates between the modules (thesis Figure 3.2).

Public API: :class:`RuleEngine` (the host), the tick's inputs (:class:`TickInput` and its
parts), :class:`Decision`, and the authoring tools :func:`check_rules` and
:func:`run_rule_tests`.
"""

from supervisor.rules.decision import Decision, safe_default
from supervisor.rules.engine import (
    EngineStatus,
    RuleEngine,
    RuleFaults,
    freeze_startup_objects,
    install_sighup,
)
from supervisor.rules.facts import (
    HOST_TEMPLATES,
    HeardFacts,
    LeaderFacts,
    LinkFacts,
    OperatorCommand,
    OwnFacts,
    PeerFacts,
    RuleConfig,
    TickInput,
)
from supervisor.rules.source import RuleProblem

__all__ = [
    "HOST_TEMPLATES",
    "Decision",
    "EngineStatus",
    "HeardFacts",
    "LeaderFacts",
    "LinkFacts",
    "OperatorCommand",
    "OwnFacts",
    "PeerFacts",
    "RuleConfig",
    "RuleEngine",
    "RuleFaults",
    "RuleProblem",
    "TickInput",
    "freeze_startup_objects",
    "install_sighup",
    "safe_default",
]
