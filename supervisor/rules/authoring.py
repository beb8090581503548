"""Tools for rule authors: check rule files, and run the test cases kept beside them.

Test cases live in ``DIR/tests/*.toml``. A file holds ``[[case]]`` tables::

    [[case]]
    name = "emergency space: collision avoidance alone"
    given = { own = { role = "follower" }, peers = [{ id = 2, zone = "emergency" }],
              proposals = [{ module = "collision_avoidance", heading = 1.0 }] }
    expect = { module = "collision_avoidance", in_control = true }

``given`` is one tick's input (see :func:`tick_input`): ``now``, ``own``, ``leader``,
``peers``, ``heard`` (default: the peers and the leader), ``link``, ``proposals``,
``operator``, ``succession``, ``config``. A case with
``[[case.step]]`` runs several ticks: each step's ``given`` is merged onto the case's
``given`` (tables merged key by key, lists replaced; ``leader = false`` removes the leader),
its ``at`` sets ``now``, and its ``expect`` (optional) is checked after that tick. ``expect``
keys are :class:`~supervisor.rules.decision.Decision` fields (``module``, ``mode``,
``in_control``, ``action``, ``weights``, ``heading``, ``new_leader_id``, ``formation_index``,
``rank_first``, ``agent_enabled``, ``loiter_seq``, ``fallback``, ``rule``, ``mode_times``),
plus ``reason_contains`` and ``leader_reason_contains``.

Each case runs on a fresh engine, so cases do not leak state into each other. The runner also
watches which rules fired: a rule no case fires is reported, so every rule has cases.
"""

from __future__ import annotations

import logging
import math
import tomllib
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from supervisor.errors import RuleError, os_error_text
from supervisor.model import Mode, Module, Proposal
from supervisor.rules.decision import Decision
from supervisor.rules.engine import RuleEngine, RulesPath
from supervisor.rules.facts import (
    HeardFacts,
    LeaderFacts,
    LinkFacts,
    OperatorCommand,
    OwnFacts,
    PeerFacts,
    RuleConfig,
    TickInput,
)
from supervisor.rules.image_cache import cache_key, has_image, store_image
from supervisor.rules.source import RuleProblem, load_rules, new_environment, rule_files

FLOAT_TOLERANCE = 1e-6


def check_rules(rules: RulesPath, *, allow_override: bool = False) -> list[RuleProblem]:
    """Load the rule files into a scratch environment; every problem found, in file order.

    A set that checks clean is kept as a binary image (``image_cache``): the engine that
    ``supervisor run`` builds next from the same files loads it in milliseconds instead of
    parsing it a second time (seconds on a slow board), and a set already in the cache was
    checked clean by an earlier parse of byte-identical files."""
    key = cache_key(rules, allow_override)
    if has_image(key):
        return []
    env, router = new_environment()
    try:
        loaded = load_rules(env, router, rules, allow_override=allow_override)
        store_image(key, env, router, loaded)
        return loaded.problems
    finally:
        del env


@dataclass(frozen=True, slots=True)
class CaseResult:
    """The outcome of one test case: ``FILE:LINE: PASS|FAIL name (why)``."""

    file: str
    line: int
    name: str
    passed: bool
    failures: tuple[str, ...] = ()

    def __str__(self) -> str:
        status = "PASS" if self.passed else "FAIL"
        why = f": {'; '.join(self.failures)}" if self.failures else ""
        return f"{self.file}:{self.line}: {status} {self.name}{why}"


@dataclass(slots=True)
class TestReport:
    """All case results, and the rules that no case fired.

    Coverage: ``rules`` are the loaded rules in load order, ``fire_counts`` how many times
    each fired over all cases, ``case_counts`` in how many cases each fired at least once.
    """

    results: list[CaseResult] = field(default_factory=list)
    unfired_rules: list[str] = field(default_factory=list)
    rules: list[str] = field(default_factory=list)
    fire_counts: Counter[str] = field(default_factory=Counter)
    case_counts: Counter[str] = field(default_factory=Counter)

    @property
    def coverage(self) -> float:
        """The share of the loaded rules some case fires (1.0 when there are none)."""
        if not self.rules:
            return 1.0
        return sum(1 for r in self.rules if self.fire_counts[r]) / len(self.rules)

    @property
    def ok(self) -> bool:
        """True when every case passed and every rule fired in some case."""
        return all(r.passed for r in self.results) and not self.unfired_rules and bool(
            self.results)


def case_files(rules: RulesPath) -> list[Path]:
    """The ``tests/*.toml`` files beside the rule directories."""
    dirs = [rules] if isinstance(rules, str | Path) else list(rules)
    out: list[Path] = []
    for d in dirs:
        d = Path(d)
        base = d.parent if d.is_file() else d
        out.extend(sorted((base / "tests").glob("*.toml")))
    return out


def run_rule_tests(rules: RulesPath, *, allow_override: bool = False,
                   cases: Sequence[Path] | None = None) -> list[CaseResult]:
    """Run every test case (see the module docstring); one result per case."""
    return run_rule_test_report(rules, allow_override=allow_override, cases=cases).results


def run_rule_test_report(rules: RulesPath, *, allow_override: bool = False,
                         cases: Sequence[Path] | None = None) -> TestReport:
    """Like :func:`run_rule_tests`, plus which loaded rules no case fired."""
    problems = check_rules(rules, allow_override=allow_override)
    if problems:
        raise RuleError(f"rules do not check: {problems[0]}"
                        + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    files = list(cases) if cases is not None else case_files(rules)
    report = TestReport()
    names: list[str] = []
    for path in files:
        for line, case in read_cases(path):
            result, case_fired, rule_names = _run_case(rules, allow_override, path, line, case)
            report.results.append(result)
            report.fire_counts.update(case_fired)
            report.case_counts.update(case_fired.keys())
            names = rule_names or names
    fired = set(report.fire_counts)
    if not files:
        report.results.append(CaseResult(str(rules), 0, "test cases", False,
                                         ("no test case files (tests/*.toml) found",)))
    if names:
        report.rules = names
        report.unfired_rules = [n for n in names if n not in fired]
    return report


def read_cases(path: Path) -> list[tuple[int, dict[str, Any]]]:
    """The ``[[case]]`` tables of a case file, each with its line; ``RuleError`` naming the
    file for one that does not read or parse."""
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RuleError(f"{path}: {exc}") from exc
    except OSError as exc:
        raise RuleError(f"{path}: cannot read: {os_error_text(exc)}") from exc
    cases = data.get("case", [])
    if not isinstance(cases, list):
        raise RuleError(f"{path}: 'case' must be an array of tables ([[case]])")
    unknown = set(data) - {"case"}
    if unknown:
        raise RuleError(f"{path}: unknown top-level key(s): {', '.join(sorted(unknown))}")
    lines = [k + 1 for k, ln in enumerate(text.splitlines()) if ln.strip() == "[[case]]"]
    return [(lines[k] if k < len(lines) else 0, c) for k, c in enumerate(cases)]


def case_steps(case: dict[str, Any]) -> list[tuple[dict[str, Any], TickInput]]:
    """A case's ticks: each step's ``expect`` and its input (the step's ``given`` merged onto
    the case's, ``now`` from its ``at``; see the module docstring). ``RuleError`` (or
    ``ValueError``/``TypeError``/``KeyError``) for a case that does not make sense."""
    unknown = set(case) - {"name", "given", "expect", "step", "run_limit"}
    if unknown:
        raise RuleError(f"unknown key(s) {', '.join(sorted(unknown))}")
    base = case.get("given", {})
    steps = case.get("step") or [{"given": {}, "expect": case.get("expect", {})}]
    if "step" in case and "expect" in case:
        steps = [*steps[:-1], {**steps[-1],
                               "expect": {**case["expect"], **steps[-1].get("expect", {})}}]
    out = []
    now = float(base.get("now", 0.0))
    for k, step in enumerate(steps):
        unknown = set(step) - {"given", "expect", "at"}
        if unknown:
            raise RuleError(f"step {k + 1}: unknown key(s) {', '.join(sorted(unknown))}")
        given = _merge(base, step.get("given", {}))
        now = float(step.get("at", given.get("now", now if k == 0 else now + 1.0)))
        given["now"] = now
        out.append((dict(step.get("expect", {})), tick_input(given)))
    return out


def _run_case(rules: RulesPath, allow_override: bool, path: Path, line: int,
              case: dict[str, Any]) -> tuple[CaseResult, Counter[str], list[str]]:
    name = str(case.get("name", f"case at line {line}"))
    fired: Counter[str] = Counter()
    try:
        steps = case_steps(case)
        failures: list[str] = []
        quiet = _QuietEngineLog()
        with quiet, RuleEngine(rules, run_limit=int(case.get("run_limit", 1000)),
                        allow_override=allow_override) as engine:
            names = engine.rule_names
            watch = engine.watch_firings()
            for k, (expect, inp) in enumerate(steps):
                decision = engine.tick(inp)
                fired.update(watch())
                label = f"step {k + 1} (t={inp.now:g}): " if len(steps) > 1 else ""
                failures.extend(label + f for f in compare(decision, expect))
        return CaseResult(str(path), line, name, not failures, tuple(failures)), fired, names
    except (RuleError, ValueError, TypeError, KeyError) as exc:
        return CaseResult(str(path), line, name, False, (f"bad case: {exc}",)), fired, []


class _QuietEngineLog:
    """Cases feed bad input on purpose; the engine's warnings about it are not news."""

    def __enter__(self) -> None:
        self._logger = logging.getLogger("supervisor.rules.engine")
        self._level = self._logger.level
        self._logger.setLevel(logging.CRITICAL)

    def __exit__(self, *exc: object) -> None:
        self._logger.setLevel(self._level)


def _merge(base: Mapping[str, Any], patch: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in patch.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _only(table: Mapping[str, Any], allowed: set[str], what: str) -> dict[str, Any]:
    unknown = set(table) - allowed
    if unknown:
        raise RuleError(f"{what}: unknown key(s) {', '.join(sorted(unknown))} (allowed: "
                        f"{', '.join(sorted(allowed))})")
    return dict(table)


def tick_input(given: Mapping[str, Any]) -> TickInput:
    """A :class:`TickInput` from a case's ``given`` table (defaults for what it omits).

    ``own`` defaults to aircraft 2, a follower in formation with fresh telemetry;
    ``proposals`` lists ``{module, heading, altitude, speed, urgency, mode}``.
    """
    g = _only(given, {"now", "own", "leader", "peers", "heard", "link", "proposals",
                      "operator", "succession", "config"}, "given")
    own_t = _only(g.get("own", {}), {f for f in OwnFacts.__dataclass_fields__} | {"id"}, "own")
    if "id" in own_t:
        own_t["aircraft_id"] = own_t.pop("id")
    own_t.setdefault("aircraft_id", 2)
    leader_t = g.get("leader")
    leader = None
    if leader_t not in (None, False):
        leader = LeaderFacts(**_only(leader_t, set(LeaderFacts.__dataclass_fields__), "leader"))
    peers = [PeerFacts(**_only(p, set(PeerFacts.__dataclass_fields__), "peer"))
             for p in g.get("peers", [])]
    proposals = []
    for p in g.get("proposals", []):
        p = _only(p, {"module", "heading", "altitude", "speed", "urgency", "mode", "reason"},
                  "proposal")
        module = Module(p.pop("module"))
        mode = Mode(p.pop("mode")) if "mode" in p else None
        proposals.append(Proposal(module, mode=mode, **p))
    heard = None
    if "heard" in g:
        heard = [HeardFacts(**_only(h, set(HeardFacts.__dataclass_fields__), "heard"))
                 for h in g["heard"]]
    commands = [OperatorCommand(**_only(c, {"seq", "command", "argument"}, "operator"))
                for c in g.get("operator", [])]
    return TickInput(
        now=float(g.get("now", 0.0)),
        own=OwnFacts(**own_t),
        leader=leader,
        peers=peers,
        link=LinkFacts(**_only(g.get("link", {}), set(LinkFacts.__dataclass_fields__), "link")),
        proposals=proposals,
        operator=commands,
        succession=tuple(int(i) for i in g.get("succession", ())),
        config=RuleConfig(**_only(g.get("config", {}), set(RuleConfig.__dataclass_fields__),
                                  "config")),
        heard=heard,
    )


_EXPECT_KEYS = {"module", "mode", "in_control", "action", "weights", "heading", "altitude",
                "speed", "new_leader_id", "formation_index", "rank_first", "agent_enabled",
                "loiter_seq", "fallback",
                "rule", "mode_times", "reason_contains", "leader_reason_contains", "priority"}


def compare(decision: Decision, expect: Mapping[str, Any]) -> list[str]:
    """Differences between a decision and a case's ``expect`` table, as readable lines."""
    _only(expect, _EXPECT_KEYS, "expect")
    out: list[str] = []
    for key, want in expect.items():
        if key == "reason_contains":
            if str(want) not in decision.reason:
                out.append(f"reason {decision.reason!r} does not contain {want!r}")
            continue
        if key == "leader_reason_contains":
            if str(want) not in decision.leader_reason:
                out.append(f"leader_reason {decision.leader_reason!r} does not contain "
                           f"{want!r}")
            continue
        got: Any = getattr(decision, key)
        if key == "weights":
            got_map = {str(m): w for m, w in got.items()}
            want_map = {str(m): float(w) for m, w in want.items()}
            if set(got_map) != set(want_map) or any(
                    not math.isclose(got_map[m], want_map[m], abs_tol=FLOAT_TOLERANCE)
                    for m in want_map):
                out.append(f"weights: expected {want_map}, got {got_map}")
            continue
        if key == "mode_times":
            got_map = {str(m): t for m, t in got.items()}
            for m, t in want.items():
                if not math.isclose(got_map.get(m, 0.0), float(t), abs_tol=FLOAT_TOLERANCE):
                    out.append(f"mode_times[{m}]: expected {t}, got {got_map.get(m, 0.0)}")
            continue
        if want == "none" and key in ("new_leader_id", "formation_index", "rank_first",
                                      "loiter_seq", "heading", "altitude", "speed"):
            want = None
        if isinstance(got, float) and isinstance(want, int | float) and not isinstance(
                want, bool):
            if not math.isclose(got, float(want), abs_tol=FLOAT_TOLERANCE):
                out.append(f"{key}: expected {want}, got {got}")
        elif (str(got) if isinstance(got, Module | Mode) else got) != want:
            shown = str(got) if isinstance(got, Module | Mode) else got
            out.append(f"{key}: expected {want!r}, got {shown!r}")
    if out:
        out.append(f"(decided by rule {decision.rule}: {decision.reason})")
    return out


__all__ = [
    "CaseResult",
    "TestReport",
    "case_files",
    "case_steps",
    "check_rules",
    "compare",
    "read_cases",
    "rule_files",
    "run_rule_test_report",
    "run_rule_tests",
    "tick_input",
]
