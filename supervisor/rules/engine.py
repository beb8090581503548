"""The CLIPS engine host: facts in, a bounded run, a decision out, every tick.

One :class:`RuleEngine` owns one CLIPS environment. CLIPS is single-threaded, so the engine
belongs to the thread that first calls :meth:`RuleEngine.tick` (the control loop); other
threads hand it operator commands through :meth:`RuleEngine.post` (a queue) and ask for a
reload with :meth:`RuleEngine.request_reload` (a flag, safe from a signal handler).

Each tick:

1. input facts are updated in place: a fact whose slots did not change is not touched, a
   changed one is ``modify``-ed (CLIPS keeps its index and re-matches only what changed),
   peers that appear are asserted and peers that vanish are retracted. The benchmark
   ``benchmarks/bench_rules.py`` compares this with retract-and-assert of every input fact;
2. operator commands received this tick are asserted (a ``seq`` already seen is dropped);
3. the engine runs at most ``run_limit`` rule firings;
4. CLIPS's error output is checked (``env.run()`` does not raise when an action fails,
   clipspy issue 48), and a run that used the whole limit counts as "did not settle";
5. the ``decision`` fact, ``request`` facts, ``mode-time`` facts, the ``agent`` and the
   ``operator-loiter`` fact are read; requests and left-over operator commands are
   retracted (nothing asserted by the host outlives its tick, so memory does not grow).

On a runtime error, an unsettled run or no decision, the tick's decision is
:func:`~supervisor.rules.decision.safe_default` with ``fallback`` True; the fault is counted
in :attr:`RuleEngine.faults`, logged once per distinct message, and kept in
:meth:`RuleEngine.status` for the heartbeat. The control loop never stalls on the rules.

The host never keeps clipspy ``Fact`` objects: clipspy 1.0.6's ``Fact.__del__`` calls
``ReleaseFact`` with the wrong arity and swallows the ``TypeError``, so every fact it wraps
stays held and is never freed once retracted (memory grows every tick). The host holds raw
fact pointers with its own ``RetainFact``/``ReleaseFact`` and reads facts without holding them,
and uses its own FactBuilder/FactModifier per template.

State that persists across ticks (failsafe stage and timer, agent on/off, elected leader,
mode times) lives in CLIPS facts owned by the rules. The host keeps only: the operator
commands accepted in the last minute (``supervisor.command_filter``: a retransmission acts
once, a replay is refused, a ground station that restarted its numbering is heard) and the
previous tick's ``now`` (for ``clock.dt``).
"""

from __future__ import annotations

import gc
import logging
import queue
import re
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, NoReturn

import clips
from clips._clips import ffi, lib
from clips.common import CLIPSType
from clips.facts import fact_pp_string
from clips.values import CLIPS_VALUES, clips_value, python_value

from supervisor import lifecycle
from supervisor.command_filter import CommandFilter
from supervisor.errors import RuleError
from supervisor.model import Mode, Module
from supervisor.rules.decision import Decision, safe_default
from supervisor.rules.facts import (
    CLOCK_SLOTS,
    HEARD_SLOTS,
    LINK_SLOTS,
    OWN_SLOTS,
    PEER_SLOTS,
    PROPOSING_MODULES,
    STATE_TEMPLATES,
    OperatorCommand,
    Sanitiser,
    TickInput,
)
from supervisor.rules.image_cache import cache_key, load_image, store_image
from supervisor.rules.source import (
    CaptureRouter,
    LoadResult,
    RuleProblem,
    clips_message,
    load_rules,
    new_environment,
)

_FLOAT, _SYMBOL = int(CLIPSType.FLOAT), int(CLIPSType.SYMBOL)
_INTEGER, _STRING = int(CLIPSType.INTEGER), int(CLIPSType.STRING)
log = logging.getLogger(__name__)

RulesPath = Path | Sequence[Path]
UpdateStrategy = Literal["modify", "replace"]

_NIL = clips.Symbol("nil")
_FIRE_RE = re.compile(r"FIRE\s+\d+\s+([^:\s]+):")


@dataclass(slots=True)
class RuleFaults:
    """Counters of what went wrong, for the heartbeat and the status report."""

    runtime_errors: int = 0
    run_limit_hits: int = 0
    no_decision: int = 0
    fallbacks: int = 0
    ambiguous_decisions: int = 0
    sanitised_values: int = 0
    unhandled_commands: int = 0
    duplicate_commands: int = 0  # retransmissions (acted on once) and refused replays
    replayed_commands: int = 0
    warnings: int = 0
    reload_failures: int = 0
    reloads: int = 0


@dataclass(frozen=True, slots=True)
class TickSnapshot:
    """One tick as the rules saw it, for explaining the decision: ``facts`` (template,
    slots as plain Python) after the run and before the host's clean-up (the input facts,
    the rules' state, every claim, the decision), ``fired`` the rules fired in that run in
    order, and the ``decision`` the host read."""

    now: float
    facts: tuple[tuple[str, dict[str, Any]], ...]
    fired: tuple[str, ...]
    decision: Decision


@dataclass(frozen=True, slots=True)
class EngineStatus:
    """The engine's health as the heartbeat reports it."""

    healthy: bool
    last_fault: str | None
    last_reload_error: str | None
    rules: int
    faults: dict[str, int] = field(default_factory=dict)


def install_sighup(engine: RuleEngine) -> Any:
    """Make SIGHUP reload ``engine``'s rules at its next tick; returns the previous handler.

    The handler only sets a flag (:meth:`RuleEngine.request_reload`): the reload itself runs
    in the control loop's thread, which owns the CLIPS environment. Call from the main thread.
    """
    import signal

    return signal.signal(signal.SIGHUP, lambda _sig, _frame: engine.request_reload())


def format_problems(problems: Sequence[RuleProblem], limit: int = 3) -> str:
    """Problems as one line: the first few, and how many more."""
    shown = "; ".join(str(p) for p in problems[:limit])
    more = len(problems) - limit
    return shown + (f" (and {more} more)" if more > 0 else "")


def freeze_startup_objects() -> int:
    """Collect once, then move every object alive now out of the garbage collector's reach.

    For a long-running process after start-up (DBC, rules, modules loaded): Python's full
    collections scan every tracked object, and with the supervisor loaded that is tens of
    thousands of them (7-25 ms on the development machine; ``benchmarks/bench_rules.py``
    prints the figure for the machine it runs on).
    Frozen objects are still freed by reference counting; only reference cycles among them
    are never collected, which for start-up objects that live until exit costs nothing.
    Process-wide (``gc.freeze``); returns how many objects were frozen.
    """
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()


class _Session:
    """One loaded CLIPS environment and the host's handles on its input facts."""

    def __init__(self, env: clips.Environment, router: CaptureRouter, loaded: LoadResult):
        self.env = env
        self.router = router
        self.loaded = loaded
        self.tpl = {t.name: t for t in env.templates() if not t.implied}
        # key -> (fact, slots last written)
        #: the single input facts and their last slots (a dict, or a row for those written
        #: by ``_set_row``: clock, own, link)
        self.single: dict[str, tuple[Any, Any]] = {}
        # key -> (fact, its row: Sanitiser.peer_row, heard_row)
        self.peers: dict[int, tuple[Any, tuple[object, ...]]] = {}
        self.heard: dict[int, tuple[Any, tuple[object, ...]]] = {}
        self.proposals: dict[str, tuple[Any, dict[str, object]]] = {}
        self.modifiers: dict[str, Any] = {}
        self.builders: dict[str, Any] = {}
        self.slot_names: dict[str, list[tuple[str, bytes]]] = {}
        # One CLIPSValue for every slot written or read: FBPutSlot/FMPutSlot copy the value
        # and python_value copies it out, so the host need not allocate one per slot.
        self.value = ffi.new("CLIPSValue *")
        self.encoded: dict[str, bytes] = {}
        #: a row template's slot names, encoded (``_modify_row``), by the names tuple
        self.row_keys: dict[tuple[str, ...], tuple[bytes, ...]] = {}
        # template pointers, looked up once (a reload builds a new session)
        self.tpl_ptr: dict[str, Any] = {}
        # symbols read back, by their bytes: decoding and interning each one every tick
        # costs more than the lookup
        self.symbols: dict[bytes, clips.Symbol] = {}
        self.strings: dict[bytes, str] = {}  # the same for strings (rule reasons)
        # the RuleConfig object the ``config`` fact was last written from (frozen: the
        # same object gives the same slots, so a ``modify`` tick need not rebuild them)
        self.config_src: object = None

    def close(self) -> None:
        # Fact handles reference the environment's memory: drop them before it goes.
        for table in (self.single, self.peers, self.heard, self.proposals):
            for fact, _ in table.values():
                lib.ReleaseFact(fact)
        self.single.clear()
        self.peers.clear()
        self.proposals.clear()
        self.tpl.clear()
        self.tpl_ptr.clear()
        for modifier in self.modifiers.values():
            lib.FMDispose(modifier)
        self.modifiers.clear()
        for builder in self.builders.values():
            lib.FBDispose(builder)
        self.builders.clear()


def _load(rules: RulesPath, allow_override: bool) -> tuple[_Session | None, list[RuleProblem]]:
    # Rules already parsed and checked in this process come back from their binary image.
    key = cache_key(rules, allow_override)
    cached = load_image(key)
    if cached is not None:
        return _Session(*cached), []
    env, router = new_environment()
    loaded = load_rules(env, router, rules, allow_override=allow_override)
    if loaded.problems:
        del env
        return None, loaded.problems
    store_image(key, env, router, loaded)
    return _Session(env, router, loaded), []


class RuleEngine:
    """Hosts the rules of ``rules_dir`` (one directory, or several loaded in order).

    Refuses to start (``RuleError``) on rules that do not check. ``run_limit`` bounds the rule
    firings per tick. ``allow_override`` accepts redefinitions across files without the
    ``; override: NAME`` comment. ``update`` chooses how input facts are refreshed
    (``"modify"``: in place, only what changed; ``"replace"``: retract and assert all; kept
    for the benchmark).
    """

    def __init__(self, rules_dir: RulesPath, *, run_limit: int = 1000,
                 allow_override: bool = False, update: UpdateStrategy = "modify",
                 gc_pause: bool = True) -> None:
        if run_limit < 1:
            raise RuleError(f"run_limit must be >= 1, got {run_limit}")
        if update not in ("modify", "replace"):
            raise RuleError(f"update must be 'modify' or 'replace', got {update!r}")
        self.rules_dir = rules_dir
        self.run_limit = run_limit
        self.allow_override = allow_override
        self.update = update
        self.gc_pause = gc_pause
        self.faults = RuleFaults()
        self.last_reload_error: str | None = None
        self.last_fault: str | None = None
        self._logged: set[str] = set()
        self._owner: int | None = None
        self._posted: queue.SimpleQueue[OperatorCommand] = queue.SimpleQueue()
        self._reload_requested = threading.Event()
        # one per source (radio, ground link): each numbers its commands on its own
        self._commands: dict[str, CommandFilter] = {}
        self._prev_now: float | None = None
        self._tick_count = 0
        self._closed = False
        self._watching = False
        self._fired: Counter[str] = Counter()
        self._fired_order: list[str] = []
        self._capture = False
        self.last_snapshot: TickSnapshot | None = None
        session, problems = _load(rules_dir, allow_override)
        if session is None:
            raise RuleError(f"rules do not check: {format_problems(problems)}")
        self._session: _Session | None = session
        lifecycle.track(self, f"rule engine {self._describe(rules_dir)}")

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> RuleEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    def shutdown(self) -> None:
        """Release the CLIPS environment (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._session is not None:
            self._session.close()
            self._session = None
        lifecycle.untrack(self)

    @staticmethod
    def _describe(rules: RulesPath) -> str:
        if isinstance(rules, str | Path):
            return str(rules)
        return ", ".join(str(p) for p in rules)

    @property
    def rule_names(self) -> list[str]:
        """Names of the loaded rules, in load order."""
        s = self._live()
        return [c.name for c in s.loaded.rules]

    def _live(self) -> _Session:
        if self._session is None:
            raise RuleError("rule engine is shut down")
        return self._session

    # ------------------------------------------------------------------ other threads
    def post(self, command: OperatorCommand) -> None:
        """Queue an operator command from any thread; it enters the rules at the next tick."""
        self._posted.put(command)

    def request_reload(self) -> None:
        """Ask for a reload at the start of the next tick (safe from a SIGHUP handler)."""
        self._reload_requested.set()

    # ------------------------------------------------------------------ reload
    def reload(self, rules_dir: RulesPath | None = None) -> bool:
        """Check and load ``rules_dir`` (default: the current one) in a fresh environment.

        On success the new rules replace the old ones and the rules' state facts (agent,
        failsafe stage, elected leader, mode times, ...) are carried over. On failure the last
        good rules stay, the reason is logged and kept in :attr:`last_reload_error`, and the
        result is False.
        """
        old = self._live()
        target = self.rules_dir if rules_dir is None else rules_dir
        session, problems = _load(target, self.allow_override)
        if session is None:
            self.faults.reload_failures += 1
            self.last_reload_error = (
                f"reload of {self._describe(target)} rejected, keeping the previous rules: "
                f"{format_problems(problems)}")
            log.error("%s", self.last_reload_error)
            return False
        try:
            self._carry_state(old, session)
        except (clips.CLIPSError, ValueError, TypeError) as exc:
            session.close()
            self.faults.reload_failures += 1
            self.last_reload_error = f"reload rejected: cannot carry rule state over: {exc}"
            log.error("%s", self.last_reload_error)
            return False
        old.close()
        self._session = session
        self.rules_dir = target
        self.last_reload_error = None
        self.faults.reloads += 1
        self._logged.clear()
        log.info("rules reloaded from %s (%d rules)", self._describe(target),
                 len(session.loaded.rules))
        return True

    @staticmethod
    def _carry_state(old: _Session, new: _Session) -> None:
        for name in STATE_TEMPLATES:
            old_t, new_t = old.tpl.get(name), new.tpl.get(name)
            if old_t is None or new_t is None:
                continue
            saved = [slots for _, slots in _rows(old, name)]
            if not saved:
                continue
            for ptr, _ in _rows(new, name):
                lib.Retract(ptr)
            for slots in saved:
                lib.ReleaseFact(_assert(new, name, slots))

    # ------------------------------------------------------------------ the tick
    def tick(self, inp: TickInput) -> Decision:
        """Run one decision tick (see the module docstring). Never raises for rule faults."""
        ident = threading.get_ident()
        if self._owner is None:
            self._owner = ident
        elif self._owner != ident:
            raise RuleError("RuleEngine.tick called from a second thread; CLIPS is "
                            "single-threaded (feed other threads through post())")
        if self._reload_requested.is_set():
            self._reload_requested.clear()
            self.reload()
        s = self._live()
        if not (self.gc_pause and gc.isenabled()):
            return self._tick(s, inp)
        # No garbage collection inside the tick: a collection that falls due here runs at
        # the first allocation after it, outside the decision (see gc_pause).
        gc.disable()
        try:
            return self._tick(s, inp)
        finally:
            gc.enable()

    def _tick(self, s: _Session, inp: TickInput) -> Decision:
        sanitiser = Sanitiser()
        commands = list(inp.operator)
        while True:
            try:
                commands.append(self._posted.get_nowait())
            except queue.Empty:
                break
        self._update_inputs(s, inp, sanitiser)
        self._assert_commands(s, commands, sanitiser, inp.now)
        if sanitiser.count:
            self.faults.sanitised_values += sanitiser.count
            self._log_once(logging.WARNING, "sanitised:" + ",".join(sorted(sanitiser.fields)),
                           "non-finite input replaced before the rules saw it: "
                           + ", ".join(sorted(sanitiser.fields)))
        fired = s.env.run(self.run_limit)
        fault = None
        errors = s.router.take_errors()
        warnings = "".join(s.router.warnings)
        s.router.warnings.clear()
        output = s.router.take_output()
        if self._watching and output:
            output = self._take_firings(output)
        if output.strip():
            log.debug("rules printed: %s", output.strip())
        if warnings.strip():
            self.faults.warnings += 1
            self._log_once(logging.WARNING, "warn:" + warnings, "rule warning: "
                           + clips_message(warnings)[0])
        if errors.strip():
            self.faults.runtime_errors += 1
            fault = f"rule runtime error: {clips_message(errors)[0]}"
        elif fired >= self.run_limit:
            self.faults.run_limit_hits += 1
            fault = (f"rules did not settle: run limit of {self.run_limit} firings reached "
                     f"(a rule loop?)")
        decision = self._read(s, inp, fault)
        if self._capture:
            self._capture = False
            self.last_snapshot = TickSnapshot(
                now=float(inp.now), facts=_all_facts(s), fired=tuple(self._fired_order),
                decision=decision)
        self._fired_order.clear()
        self._cleanup(s)
        self._tick_count += 1
        return decision

    # ------------------------------------------------------------------ input facts
    def _set(self, s: _Session, table: dict[Any, tuple[Any, Any]], key: Any,
             template: str, slots: dict[str, object]) -> None:
        """Write one input fact: modify what changed, or retract and assert (``replace``)."""
        entry = table.get(key)
        if entry is not None:
            fact, last = entry
            if self.update == "modify":
                # what differs in value or in type (1 and 1.0, a symbol and a string are
                # equal in Python, not in CLIPS); nothing: the fact stays as it is
                get = last.get
                changed = [(n, v) for n, v in slots.items()
                           if type(o := get(n)) is not type(v) or o != v]
                if changed:
                    _modify(s, template, fact, changed)
                    table[key] = (fact, slots)
                return
            _release_and_retract(s, fact)
        table[key] = (_assert(s, template, slots), slots)

    def _set_row(self, s: _Session, table: dict[Any, tuple[Any, Any]], key: Any,
                 template: str, names: tuple[str, ...], row: tuple[object, ...]) -> None:
        """:meth:`_set` for a fact given as a row of slots in ``names`` order whose slots
        each always have one type (:meth:`Sanitiser.peer_row`): equal rows are the same
        fact for CLIPS, so an unchanged one is found by one comparison, a changed one
        without building a dict of its slots."""
        entry = table.get(key)
        if entry is not None:
            fact, last = entry
            if self.update == "modify":
                if row != last:
                    _modify_row(s, template, fact, names, last, row)
                    table[key] = (fact, row)
                return
            _release_and_retract(s, fact)
        table[key] = (_assert(s, template, dict(zip(names, row, strict=True))), row)

    def _drop(self, s: _Session, table: dict[Any, tuple[Any, Any]], key: Any) -> None:
        entry = table.pop(key, None)
        if entry is not None:
            _release_and_retract(s, entry[0])

    def _update_inputs(self, s: _Session, inp: TickInput, san: Sanitiser) -> None:
        now = san.age(inp.now, "now")
        dt = 0.0 if self._prev_now is None else max(0.0, now - self._prev_now)
        self._prev_now = now
        self._set_row(s, s.single, "clock", "clock", CLOCK_SLOTS, (now, dt, self._tick_count))
        if inp.config is not s.config_src or self.update != "modify" \
                or "config" not in s.single:
            self._set(s, s.single, "config", "config", san.config(inp.config))
            s.config_src = inp.config
        self._set_row(s, s.single, "own", "own", OWN_SLOTS, san.own_row(inp.own))
        self._set_row(s, s.single, "link", "link", LINK_SLOTS, san.link_row(inp.link))
        self._set(s, s.single, "succession", "succession",
                  {"order": [int(i) for i in inp.succession]})
        if inp.leader is None:
            self._drop(s, s.single, "leader")
        else:
            self._set(s, s.single, "leader", "leader", san.leader(inp.leader))
        seen: set[int] = set()
        for p in inp.peers:
            row = san.peer_row(p)
            pid = int(p.id)
            if pid in seen:
                raise RuleError(f"peer {pid} appears twice in one tick")
            seen.add(pid)
            self._set_row(s, s.peers, pid, "peer", PEER_SLOTS, row)
        for pid in [k for k in s.peers if k not in seen]:
            self._drop(s, s.peers, pid)
        heard: set[int] = set()
        for h in inp.heard_facts():
            hid = int(h.id)
            if hid in heard:
                raise RuleError(f"aircraft {hid} heard twice in one tick")
            heard.add(hid)
            self._set_row(s, s.heard, hid, "heard", HEARD_SLOTS, san.heard_row(h))
        for hid in [k for k in s.heard if k not in heard]:
            self._drop(s, s.heard, hid)
        by_module: dict[str, Any] = {}
        for prop in inp.proposals:
            name = str(prop.source)
            if name not in PROPOSING_MODULES:
                raise RuleError(f"proposal from {name!r}: only {', '.join(PROPOSING_MODULES)} "
                                "propose")
            by_module[name] = prop
        for name in PROPOSING_MODULES:
            self._set(s, s.proposals, name, "proposal",
                      san.proposal(name, by_module.get(name)))

    def _assert_commands(self, s: _Session, commands: list[OperatorCommand],
                         san: Sanitiser, now: float) -> None:
        for cmd in commands:
            verdict = self._commands.setdefault(cmd.source, CommandFilter()).check(cmd, now)
            if verdict != "accept":
                self.faults.duplicate_commands += 1
                if verdict == "replay":
                    self.faults.replayed_commands += 1
                continue
            lib.ReleaseFact(_assert(s, "operator-command", san.command(cmd)))

    def _cleanup(self, s: _Session) -> None:
        """Retract what the host asserted for this tick only: left-over commands, requests."""
        for ptr, cmd in _rows(s, "operator-command"):
            self.faults.unhandled_commands += 1
            self._log_once(logging.WARNING, f"unhandled:{cmd['command']}",
                           f"operator command {cmd['command']} (seq {cmd['seq']}) was not "
                           "handled by any rule")
            lib.Retract(ptr)
        for ptr, _ in _rows(s, "request"):
            lib.Retract(ptr)

    # ------------------------------------------------------------------ reading back
    def _read(self, s: _Session, inp: TickInput, fault: str | None) -> Decision:
        agent_enabled = True
        for _, f in _rows(s, "agent"):
            agent_enabled = str(f["enabled"]) == "TRUE"
        loiter_seq: int | None = None
        for _, f in _rows(s, "operator-loiter"):
            if str(f["active"]) == "TRUE":
                loiter_seq = int(f["seq"])
        mode_times: dict[Mode, float] = {}
        for _, f in _rows(s, "mode-time"):
            try:
                mode_times[_mode(str(f["mode"]))] = float(f["seconds"])
            except ValueError:
                continue
        new_leader: int | None = None
        formation: int | None = None
        rank_first: int | None = None
        why = ""
        for _, f in _rows(s, "request"):
            kind = str(f["kind"])
            if kind == "change-leader":
                new_leader = int(f["value"])
                why = str(f["reason"])
            elif kind == "rank-first":
                rank_first = int(f["value"])
            else:
                formation = int(f["value"])
        extra: dict[str, Any] = {"rank_first": rank_first, "leader_reason": why,
                                 "loiter_seq": loiter_seq}
        if fault is None:
            decisions = [f for _, f in _rows(s, "decision")]
            if not decisions:
                self.faults.no_decision += 1
                fault = "rules made no decision (no claim; is the default rule missing?)"
            else:
                if len(decisions) > 1:
                    self.faults.ambiguous_decisions += 1
                    names = ", ".join(sorted(str(d["source"]) for d in decisions))
                    self._log_once(logging.WARNING, "ambiguous:" + names,
                                   f"several decisions at once ({names}); using the highest "
                                   "priority")
                d = max(decisions, key=lambda d: int(d["priority"]))
                self.last_fault = None
                decided = _decision(d, agent_enabled, new_leader, formation, mode_times)
                return replace(decided, **extra) \
                    if rank_first is not None or why or loiter_seq is not None else decided
        self.faults.fallbacks += 1
        self.last_fault = fault
        self._log_once(logging.ERROR, fault, fault + "; using the safe default decision")
        fb = safe_default(inp, agent_enabled=agent_enabled, reason=fault, mode_times=mode_times)
        return replace(fb, new_leader_id=new_leader, formation_index=formation, **extra)

    def _log_once(self, level: int, key: str, message: str) -> None:
        if key in self._logged:
            return
        if len(self._logged) > 1000:
            self._logged.clear()
        self._logged.add(key)
        log.log(level, "%s", message)

    # ------------------------------------------------------------------ authoring support
    def watch_firings(self) -> Callable[[], Counter[str]]:
        """Start recording which rules fire; the returned function drains how many times
        each fired since the last drain (CLIPS's own ``watch rules`` output, counted).

        Used by ``supervisor rules test`` (coverage: rules that no case exercises) and by
        ``supervisor replay``. A reload loads new rules unwatched: call again after one.
        """
        s = self._live()
        for rule in s.env.rules():
            rule.watch_firings = True
        self._watching = True

        def drain() -> Counter[str]:
            counts = Counter(self._fired)
            self._fired.clear()
            return counts

        return drain

    def capture_next_tick(self) -> None:
        """Keep a :class:`TickSnapshot` of the next tick (every fact after the run, the
        rules fired in order) in :attr:`last_snapshot`, for ``supervisor rules explain``.
        Rule firings are watched from now on, so the snapshot can list them."""
        if not self._watching:
            self.watch_firings()
        self._capture = True

    def _take_firings(self, output: str) -> str:
        rest = []
        for line in output.splitlines(keepends=True):
            m = _FIRE_RE.match(line)
            if m:
                self._fired[m.group(1)] += 1
                if self._capture:
                    self._fired_order.append(m.group(1))
            else:
                rest.append(line)
        return "".join(rest)

    # ------------------------------------------------------------------ reporting
    def memory_used(self) -> int:
        """Bytes CLIPS has in use (``mem-used``): flat over a long flight, or a leak."""
        return int(self._live().env.eval("(mem-used)"))

    def status(self) -> EngineStatus:
        """Health for the heartbeat: healthy unless the last tick fell back."""
        return EngineStatus(
            healthy=self.last_fault is None,
            last_fault=self.last_fault,
            last_reload_error=self.last_reload_error,
            rules=len(self._session.loaded.rules) if self._session else 0,
            faults=asdict(self.faults),
        )

    def facts(self) -> list[str]:
        """Every fact in the environment, as CLIPS prints it (for debugging and tests)."""
        s = self._live()
        out = []
        ptr = lib.GetNextFact(s.env._env, ffi.NULL)
        while ptr != ffi.NULL:
            out.append(" ".join(fact_pp_string(s.env._env, ptr).split()))
            ptr = lib.GetNextFact(s.env._env, ptr)
        return out


def _plain(value: Any) -> Any:
    """A CLIPS value as plain Python: symbols as strings, multifields as lists."""
    if isinstance(value, clips.Symbol | str):
        return str(value)
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _all_facts(s: _Session) -> tuple[tuple[str, dict[str, Any]], ...]:
    """Every fact of every (non-implied) template, in template then fact order."""
    out = []
    for name in s.tpl:
        for _, row in _rows(s, name):
            out.append((name, {k: _plain(v) for k, v in row.items()}))
    return tuple(out)


def _assert(s: _Session, template: str, slots: dict[str, object]) -> Any:
    """Assert a fact through a FactBuilder kept for its template (see :func:`_modify`)."""
    env = s.env._env
    builder = s.builders.get(template)
    if builder is None:
        builder = lib.CreateFactBuilder(env, template.encode())
        s.builders[template] = builder
    for name, value in slots.items():
        ret = lib.FBPutSlot(builder, _name(s, name), _value(s, value))
        if ret != 0:
            lib.FBAbort(builder)
            raise RuleError(f"cannot set {template}.{name} to {value!r} (error {ret})")
    fact = lib.FBAssert(builder)
    if fact == ffi.NULL:
        raise RuleError(f"cannot assert {template} fact (error {lib.FBError(env)})")
    lib.RetainFact(fact)  # the host holds it; released by _release_and_retract / close
    return fact


def _release_and_retract(s: _Session, fact: Any) -> None:
    """Drop the host's hold on a fact, then retract it.

    Order matters: CLIPS frees a retracted fact only if nobody holds it at that moment; a
    fact retracted while held and released later is never freed (memory grows per tick).
    """
    lib.ReleaseFact(fact)
    if lib.FactExistp(fact):
        lib.Retract(fact)


def _rows(s: _Session, template: str) -> list[tuple[Any, dict[str, Any]]]:
    """The facts of a template and their slots, read without holding the facts.

    clipspy's ``Template.facts()`` retains each fact it yields; a fact retained and released
    at the top level and retracted later is never freed by CLIPS, so the host reads raw.
    """
    env = s.env._env
    names = s.slot_names.get(template)
    if names is None:
        names = [(slot.name, slot.name.encode()) for slot in s.tpl[template].slots]
        s.slot_names[template] = names
    tp = s.tpl_ptr.get(template)
    if tp is None:
        tp = s.tpl_ptr[template] = s.tpl[template]._ptr()
    buf = s.value
    symbols = s.symbols
    strings = s.strings
    string = ffi.string
    out = []
    fact = _next_in_template(tp, _NULL)
    while fact != _NULL:
        row: dict[str, Any] = {}
        for name, encoded in names:
            ret = _get_fact_slot(fact, encoded, buf)
            if ret != _GSE_NO_ERROR:
                raise RuleError(f"cannot read {template}.{name} (error {ret})")
            kind = buf.header.type
            if kind == _FLOAT:
                row[name] = float(buf.floatValue.contents)
            elif kind == _SYMBOL:
                raw = string(buf.lexemeValue.contents)
                sym = symbols.get(raw)
                if sym is None:
                    if len(symbols) > 4096:  # bounded: rules may make up symbols
                        symbols.clear()
                    sym = symbols[raw] = clips.Symbol(raw.decode())
                row[name] = sym
            elif kind == _INTEGER:  # as clipspy's python_value converts them
                row[name] = int(buf.integerValue.contents)
            elif kind == _STRING:
                raw = string(buf.lexemeValue.contents)
                text = strings.get(raw)
                if text is None:
                    if len(strings) > 4096:  # bounded: reasons are made up by the rules
                        strings.clear()
                    text = strings[raw] = raw.decode()
                row[name] = text
            else:
                row[name] = python_value(env, buf)
        out.append((fact, row))
        fact = _next_in_template(tp, fact)
    return out


_next_in_template, _get_fact_slot = lib.GetNextFactInTemplate, lib.GetFactSlot
_GSE_NO_ERROR = lib.GSE_NO_ERROR


def _name(s: _Session, name: str) -> bytes:
    """A slot name as CLIPS takes it (encoded once per session)."""
    encoded = s.encoded.get(name)
    if encoded is None:
        encoded = s.encoded[name] = name.encode()
    return encoded


def _value(s: _Session, value: object) -> Any:
    """``value`` in the session's one CLIPSValue (valid until the next call)."""
    make = CLIPS_VALUES.get(type(value))
    if make is None:  # not a type the sanitiser produces: clipspy's general conversion
        return clips_value(s.env._env, value=value)
    s.value.value = make(s.env._env, value)
    return s.value


def _modifier(s: _Session, template: str, fact: Any) -> Any:
    """The FactModifier kept for ``template``, set to ``fact``.

    clipspy shares one CLIPS FactModifier between all templates of an environment; moved
    between templates of different sizes it mis-counts memory (CLIPS then prints ENVRNMNT8
    "not fully deallocated" when the environment is destroyed). One modifier per template,
    disposed in :meth:`_Session.close`, avoids that.
    """
    env = s.env._env
    modifier = s.modifiers.get(template)
    if modifier is None:
        modifier = lib.CreateFactModifier(env, ffi.NULL)
        s.modifiers[template] = modifier
    if _fm_set_fact(modifier, fact) != _FME_NO_ERROR:
        raise RuleError(f"cannot modify {template} fact (error {lib.FMError(env)})")
    return modifier


def _put(s: _Session, modifier: Any, template: str, name: str, key: Any,
         value: object) -> None:
    """Put one slot into ``modifier`` (``key``: the slot's encoded name), converted by
    :func:`_value`. (The per-tick loops put a float, the common case, themselves.)"""
    if (ret := _fm_put_slot(modifier, key, _value(s, value))) != 0:
        _put_failed(modifier, template, name, value, ret)


def _put_failed(modifier: Any, template: str, name: str, value: object, ret: int) -> NoReturn:
    """Abandon the modification and say which slot could not be put."""
    lib.FMAbort(modifier)
    raise RuleError(f"cannot set {template}.{name} to {value!r} (error {ret})")


def _commit(s: _Session, template: str, modifier: Any) -> None:
    """Make the modification; the modifier is let go of the fact either way (it would
    hold it until reset)."""
    done = _fm_modify(modifier)
    _fm_abort(modifier)
    if done == _NULL:
        raise RuleError(f"cannot modify {template} fact (error {lib.FMError(s.env._env)})")


def _modify(s: _Session, template: str, fact: Any,
            slots: Sequence[tuple[str, object]]) -> None:
    """``modify`` a fact's ``slots`` (name, value pairs) through the FactModifier kept for
    its template (:func:`_modifier`)."""
    modifier = _modifier(s, template, fact)
    encoded, env, buf = s.encoded, s.env._env, s.value
    for name, value in slots:
        key = encoded.get(name)  # _name, inlined
        if key is None:
            key = encoded[name] = name.encode()
        if type(value) is float:  # as in _modify_row
            buf.value = _create_float(env, value)
            if (ret := _fm_put_slot(modifier, key, buf)) != 0:
                _put_failed(modifier, template, name, value, ret)
        else:
            _put(s, modifier, template, name, key, value)
    _commit(s, template, modifier)


def _modify_row(s: _Session, template: str, fact: Any, names: tuple[str, ...],
                last: tuple[object, ...], row: tuple[object, ...]) -> None:
    """:func:`_modify` of the slots of ``row`` (in ``names`` order) that differ from
    ``last`` in value or in type, found and put in one pass (the per-tick path of every
    peer and heard fact: no list of changes in between, the names encoded once per
    tuple of names). The same CLIPS calls in the same order as :func:`_modify` makes."""
    modifier = _modifier(s, template, fact)
    keys = s.row_keys.get(names)
    if keys is None:
        keys = s.row_keys[names] = tuple(_name(s, n) for n in names)
    env, buf = s.env._env, s.value
    for name, key, o, value in zip(names, keys, last, row, strict=True):
        kind = type(value)
        if type(o) is kind and o == value:
            continue
        if kind is float:  # _put, inlined for a float (the common case): no call per slot
            buf.value = _create_float(env, value)
            if (ret := _fm_put_slot(modifier, key, buf)) != 0:
                _put_failed(modifier, template, name, value, ret)
        else:
            _put(s, modifier, template, name, key, value)
    _commit(s, template, modifier)


# the CLIPS calls of the per-tick path, looked up once (an attribute of the cffi library is
# looked up by name at every use)
_create_float = lib.CreateFloat  # CLIPS_VALUES[float]
_fm_set_fact, _fm_put_slot = lib.FMSetFact, lib.FMPutSlot
_fm_modify, _fm_abort = lib.FMModify, lib.FMAbort
_FME_NO_ERROR = lib.FME_NO_ERROR
_NULL = ffi.NULL


_MODES = {m.value: m for m in Mode}
_MODULES = {m.value: m for m in Module}


def _mode(text: str) -> Mode:
    """``Mode(text)`` (ValueError for an unknown one), by one dict lookup."""
    mode = _MODES.get(text)
    return Mode(text) if mode is None else mode


def _module(text: str) -> Module:
    """``Module(text)`` (ValueError for an unknown one), by one dict lookup."""
    module = _MODULES.get(text)
    return Module(text) if module is None else module


def _opt(value: object) -> float | None:
    return None if isinstance(value, clips.Symbol) else float(value)  # type: ignore[arg-type]


def _decision(d: dict[str, Any], agent_enabled: bool, new_leader: int | None,
              formation: int | None, mode_times: dict[Mode, float]) -> Decision:
    weights = {
        Module.FORMATION: float(d["w-formation"]),
        Module.COLLISION_AVOIDANCE: float(d["w-collision-avoidance"]),
        Module.NAVIGATION: float(d["w-navigation"]),
    }
    module = _module(str(d["module"]))
    if module in (Module.FORMATION, Module.COLLISION_AVOIDANCE, Module.NAVIGATION) and not any(
            weights.values()):
        weights[module] = 1.0
    total = sum(weights.values())
    weights = {m: w / total for m, w in weights.items() if w > 0} if total > 0 else {}
    return Decision(
        module=module,
        mode=_mode(str(d["mode"])),
        in_control=str(d["in-control"]) == "TRUE",
        action=str(d["action"]),
        weights=weights,
        heading=_opt(d["heading"]),
        altitude=_opt(d["altitude"]),
        speed=_opt(d["speed"]),
        new_leader_id=new_leader,
        formation_index=formation,
        agent_enabled=agent_enabled,
        fallback=False,
        reason=str(d["reason"]),
        rule=str(d["source"]),
        priority=int(d["priority"]),
        mode_times=mode_times,
    )
