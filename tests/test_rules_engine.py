"""The CLIPS engine host: decisions, faults and fallback, reload, sanitising, threads."""

from __future__ import annotations

import gc
import logging
import math
import threading
from pathlib import Path

import pytest

from supervisor.errors import RuleError
from supervisor.model import Mode, Module, Proposal, Zone
from supervisor.rules import (
    LeaderFacts,
    OperatorCommand,
    OwnFacts,
    PeerFacts,
    RuleConfig,
    RuleEngine,
    TickInput,
)
from supervisor.rules.engine import UpdateStrategy, freeze_startup_objects
from supervisor.rules.facts import GCS_SEQ_BASE

RULES = Path(__file__).resolve().parents[1] / "rules"

FORMATION = Proposal(Module.FORMATION, heading=1.0, mode=Mode.MAINTAIN)
AVOID = Proposal(Module.COLLISION_AVOIDANCE, heading=2.0, urgency=0.9)
NAV = Proposal(Module.NAVIGATION, heading=0.3)
ALL = (FORMATION, AVOID, NAV)


def tick_input(now: float = 0.0, *, zone: str | None = None, own: OwnFacts | None = None,
               leader_age: float = 0.1, proposals=ALL, operator=(), peers=None,
               succession=()) -> TickInput:
    if peers is None:
        peers = [] if zone is None else [PeerFacts(1, 10.0, zone)]
    return TickInput(
        now=now,
        own=own or OwnFacts(aircraft_id=2),
        leader=LeaderFacts(1, leader_age, heading=0.7, altitude=100.0, speed=20.0),
        peers=peers,
        proposals=list(proposals),
        operator=list(operator),
        succession=succession,
    )


# ------------------------------------------------------------------ arbitration cases
@pytest.mark.parametrize(("zone", "own", "module", "weights"), [
    ("emergency", OwnFacts(2), Module.COLLISION_AVOIDANCE, {Module.COLLISION_AVOIDANCE: 1.0}),
    ("personal", OwnFacts(2), Module.BLEND,
     {Module.COLLISION_AVOIDANCE: 0.5, Module.FORMATION: 0.5}),
    ("synchronization", OwnFacts(2), Module.FORMATION, {Module.FORMATION: 1.0}),
    (None, OwnFacts(1, role="leader"), Module.NAVIGATION, {Module.NAVIGATION: 1.0}),
    (None, OwnFacts(2, role="none", in_formation=False), Module.NAVIGATION,
     {Module.NAVIGATION: 1.0}),
])
def test_arbitration(zone, own, module, weights) -> None:
    with RuleEngine(RULES) as engine:
        d = engine.tick(tick_input(zone=zone, own=own))
    assert d.module == module
    assert dict(d.weights) == pytest.approx(weights)
    assert d.in_control and not d.fallback


def test_decision_follows_changes_tick_by_tick() -> None:
    with RuleEngine(RULES) as engine:
        seq = ["far", "personal", "emergency", "personal", "far"]
        got = [engine.tick(tick_input(k * 0.1, zone=z)).module for k, z in enumerate(seq)]
    assert got == [Module.FORMATION, Module.BLEND, Module.COLLISION_AVOIDANCE, Module.BLEND,
                   Module.FORMATION]


def test_modify_and_replace_strategies_decide_the_same() -> None:
    zones = ["far", "personal", "emergency", None, "synchronization", "emergency", "far"]
    results = {}
    for update in ("modify", "replace"):
        with RuleEngine(RULES, update=update) as engine:
            out = []
            for k, z in enumerate(zones):
                d = engine.tick(tick_input(k * 0.5, zone=z, leader_age=0.1 + k))
                out.append((d.module, d.action, d.mode, dict(d.mode_times)))
            results[update] = out
    assert results["modify"] == results["replace"]


@pytest.mark.parametrize("update", ["modify", "replace"])
def test_facts_and_memory_do_not_grow_over_many_ticks(update: UpdateStrategy) -> None:
    with RuleEngine(RULES, update=update) as engine:
        counts = []
        memory = []
        for k in range(400):
            peers = [PeerFacts(i, 50.0 + k + i, Zone.PERSONAL if (k + i) % 7 == 0 else Zone.FAR)
                     for i in range(3, 3 + (k % 5))]
            cmds = [OperatorCommand(k, "change-formation", k % 3)] if k % 10 == 0 else []
            engine.tick(tick_input(k * 0.1, peers=peers, operator=cmds, leader_age=k % 9 * 0.1))
            counts.append(len(engine.facts()))
            memory.append(engine.memory_used())
        assert max(counts[100:]) <= max(counts[:100])
        # every fact the host asserts or reads is freed again: CLIPS memory stays flat
        assert max(memory[200:]) - max(memory[100:200]) < 1024


# ------------------------------------------------------------------ operator and state
def test_agent_off_is_reported_and_survives_reload() -> None:
    with RuleEngine(RULES) as engine:
        d = engine.tick(tick_input(0.0, operator=[OperatorCommand(1, "agent-off")]))
        assert not d.agent_enabled and not d.in_control
        assert engine.reload() is True
        d = engine.tick(tick_input(1.0))
        assert not d.agent_enabled and not d.in_control
        assert d.mode_times[Mode.UNATTENDED] == pytest.approx(1.0)


def test_command_retransmission_acts_once_and_unknown_commands_are_counted() -> None:
    with RuleEngine(RULES) as engine:
        engine.tick(tick_input(0.0, operator=[OperatorCommand(5, "agent-off")]))
        engine.tick(tick_input(0.1, operator=[OperatorCommand(6, "agent-on")]))
        d = engine.tick(tick_input(0.2, operator=[OperatorCommand(5, "agent-off")]))
        assert d.agent_enabled
        assert engine.faults.duplicate_commands == 1
        engine.tick(tick_input(0.3, operator=[OperatorCommand(7, "barrel-roll")]))
        assert engine.faults.unhandled_commands == 1
        assert not any("operator-command" in f for f in engine.facts())


def test_a_ground_station_that_restarted_its_numbering_is_heard() -> None:
    """Issue 11: seq numbers already seen were ignored for good (the last 64, no time
    limit), so a restarted ground station's agent-off was dropped without a word."""
    with RuleEngine(RULES) as engine:
        engine.tick(tick_input(0.0, operator=[OperatorCommand(1, "agent-on")]))
        engine.tick(tick_input(1.0, operator=[OperatorCommand(2, "resume")]))
        d = engine.tick(tick_input(10.0, operator=[OperatorCommand(1, "agent-off")]))
        assert not d.agent_enabled
        # a replay of the old session's agent-on is still refused
        d = engine.tick(tick_input(11.0, operator=[OperatorCommand(1, "agent-on")]))
        assert not d.agent_enabled and engine.faults.replayed_commands == 1


def test_the_radio_and_the_ground_link_number_their_commands_apart(
        caplog: pytest.LogCaptureFixture) -> None:
    """The radio's GND_OperatorCommand and the MAVLink ground link each count from 1: one
    filter for both took the ground link's agent-on 1 after the radio's agent-on 1 and
    agent-off 2 for a replay, and every switch between them for a restarted station."""
    with RuleEngine(RULES) as engine, caplog.at_level(logging.WARNING):
        engine.tick(tick_input(0.0, operator=[OperatorCommand(1, "agent-on")]))
        d = engine.tick(tick_input(1.0, operator=[OperatorCommand(2, "agent-off")]))
        assert not d.agent_enabled
        d = engine.tick(tick_input(2.0, operator=[
            OperatorCommand(GCS_SEQ_BASE + 1, "agent-on", source="gcs")]))
        assert d.agent_enabled and engine.faults.duplicate_commands == 0
        d = engine.tick(tick_input(3.0, operator=[OperatorCommand(3, "agent-off")]))
        assert not d.agent_enabled
        assert not any("restarted its numbering" in r.getMessage() for r in caplog.records)
        # each source still drops its own retransmission
        d = engine.tick(tick_input(3.5, operator=[
            OperatorCommand(GCS_SEQ_BASE + 1, "agent-on", source="gcs")]))
        assert not d.agent_enabled and engine.faults.duplicate_commands == 1


def test_post_from_another_thread_reaches_the_next_tick() -> None:
    with RuleEngine(RULES) as engine:
        engine.tick(tick_input(0.0))
        t = threading.Thread(target=engine.post, args=(OperatorCommand(9, "return-home"),))
        t.start()
        t.join()
        assert engine.tick(tick_input(0.1)).action == "return_home"


def test_tick_from_a_second_thread_is_refused() -> None:
    with RuleEngine(RULES) as engine:
        engine.tick(tick_input(0.0))
        errors: list[BaseException] = []

        def other() -> None:
            try:
                engine.tick(tick_input(0.1))
            except RuleError as exc:
                errors.append(exc)

        t = threading.Thread(target=other)
        t.start()
        t.join()
        assert errors and "single-threaded" in str(errors[0])


# ------------------------------------------------------------------ sanitising
def test_non_finite_inputs_never_reach_clips(caplog: pytest.LogCaptureFixture) -> None:
    peers = [PeerFacts(3, math.nan, Zone.FAR, tcpa=math.inf, dcpa=math.nan, age=math.inf)]
    props = [Proposal(Module.FORMATION, heading=math.nan, mode=Mode.MAINTAIN),
             Proposal(Module.NAVIGATION, heading=0.2, urgency=math.nan)]
    with caplog.at_level(logging.WARNING), RuleEngine(RULES) as engine:
        for k in range(3):
            d = engine.tick(tick_input(k * 0.1, peers=peers, proposals=props,
                                       leader_age=math.nan))
        assert not d.fallback
        # 7 values, plus the peer's and the leader's ages again as their ``heard`` facts
        assert engine.faults.sanitised_values == 3 * 9
        # a NaN formation heading is "no opinion": not the formation module
        assert d.module != Module.FORMATION
    warned = [r for r in caplog.records if "non-finite" in r.getMessage()]
    assert len(warned) == 1


@pytest.mark.parametrize(("hold", "expect", "sanitised"), [
    (130.0, 130.0, 0),   # the supervisor's hold height: slot offset and layer on the leader
    (None, 100.0, 0),    # none given: the leader's own altitude
    (math.nan, 100.0, 1),  # non-finite: counted, and the leader's own altitude again
    (math.inf, 100.0, 1),
])
def test_stale_leader_hold_flies_the_hold_altitude_or_the_leader_s(
        hold: float | None, expect: float, sanitised: int) -> None:
    """A follower whose leader went stale holds the leader's heading at the fact's
    ``hold-altitude``; a missing or non-finite one falls back to the leader's altitude
    (never NaN into CLIPS, never a crash) and is counted."""
    leader = LeaderFacts(1, 6.0, heading=0.7, altitude=100.0, speed=20.0, hold_altitude=hold)
    with RuleEngine(RULES) as engine:
        d = engine.tick(TickInput(now=10.0, own=OwnFacts(aircraft_id=2), leader=leader,
                                  peers=[], proposals=list(ALL)))
        assert engine.faults.sanitised_values == sanitised
    assert d.action == "hold_heading" and d.module == Module.FAILSAFE
    assert d.altitude == pytest.approx(expect)
    assert d.heading == pytest.approx(0.7)


# ------------------------------------------------------------------ broken rules
def test_runtime_error_falls_back_and_is_logged_once(
        rules_copy: Path, caplog: pytest.LogCaptureFixture) -> None:
    (rules_copy / "zz-broken.clp").write_text(
        "(defrule divide-by-zero (clock (now ?t)) => (bind ?x (div 1 0)))\n")
    with caplog.at_level(logging.ERROR), RuleEngine(rules_copy) as engine:
        for k in range(5):
            d = engine.tick(tick_input(k * 0.1, zone="far"))
            assert d.fallback and not d.in_control and d.module == Module.NONE
        status = engine.status()
        # in emergency space collision avoidance keeps control even in fallback
        d = engine.tick(tick_input(1.0, zone="emergency"))
        assert d.fallback and d.module == Module.COLLISION_AVOIDANCE and d.in_control
    assert engine.faults.runtime_errors == 6 and engine.faults.fallbacks == 6
    assert not status.healthy and "divide by zero" in (status.last_fault or "")
    assert "divide by zero" in d.reason
    logged = [r for r in caplog.records if "divide by zero" in r.getMessage()]
    assert len(logged) == 1


def test_rule_loop_hits_the_run_limit_and_falls_back(
        rules_copy: Path, caplog: pytest.LogCaptureFixture) -> None:
    (rules_copy / "zz-loop.clp").write_text(
        "(deftemplate counter (slot n (type INTEGER)))\n"
        "(deffacts counter (counter (n 0)))\n"
        "(defrule spin ?c <- (counter (n ?n)) => (modify ?c (n (+ ?n 1))))\n")
    with caplog.at_level(logging.ERROR), RuleEngine(rules_copy, run_limit=200) as engine:
        decisions = [engine.tick(tick_input(k * 0.1)) for k in range(4)]
    assert all(d.fallback for d in decisions)
    assert engine.faults.run_limit_hits == 4
    assert "run limit of 200" in decisions[0].reason
    assert len([r for r in caplog.records if "run limit" in r.getMessage()]) == 1


def test_fault_clears_when_the_rules_recover(rules_copy: Path) -> None:
    broken = rules_copy / "zz-broken.clp"
    broken.write_text("(defrule divide-by-zero (clock (now ?t)) => (bind ?x (div 1 0)))\n")
    with RuleEngine(rules_copy) as engine:
        assert engine.tick(tick_input(0.0)).fallback
        broken.unlink()
        engine.request_reload()  # e.g. from the SIGHUP handler
        d = engine.tick(tick_input(0.1))
        assert not d.fallback and d.module == Module.FORMATION
        assert engine.status().healthy and engine.faults.reloads == 1


@pytest.mark.parametrize(("text", "expect"), [
    ("(defrule r (own (id ?i)) =>\n  (printout t (+ ?i 1) crlf)\n", "never closed"),
    ("(defrule r\n  (own (id ?i) (colour red))\n  =>)\n",
     "zz-bad.clp:2:17: defrule r: [TMPLTDEF1]"),
    ("(defrule follower-formation (own) =>)\n", "override: follower-formation"),
])
def test_refuses_to_start_on_rules_that_do_not_check(rules_copy: Path, text: str,
                                                      expect: str) -> None:
    (rules_copy / "zz-bad.clp").write_text(text)
    with pytest.raises(RuleError, match="rules do not check") as info:
        RuleEngine(rules_copy)
    assert expect in str(info.value)


def test_broken_reload_keeps_the_last_good_rules(rules_copy: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    with RuleEngine(rules_copy) as engine:
        assert engine.tick(tick_input(0.0, zone="emergency")).module == Module.COLLISION_AVOIDANCE
        (rules_copy / "zz-bad.clp").write_text("(defrule r\n  (own (colour red))\n  =>)\n")
        with caplog.at_level(logging.ERROR):
            assert engine.reload() is False
        assert "zz-bad.clp:2:" in (engine.last_reload_error or "")
        assert "keeping the previous rules" in caplog.text
        d = engine.tick(tick_input(0.1, zone="emergency"))
        assert d.module == Module.COLLISION_AVOIDANCE and not d.fallback
        assert engine.faults.reload_failures == 1
        assert engine.status().last_reload_error == engine.last_reload_error


def test_sighup_reloads_after_checking(rules_copy: Path) -> None:
    import os
    import signal

    from supervisor.rules import install_sighup

    with RuleEngine(rules_copy) as engine:
        previous = install_sighup(engine)
        try:
            engine.tick(tick_input(0.0))
            (rules_copy / "zz-bad.clp").write_text("(defrule r (own (colour red)) =>)\n")
            os.kill(os.getpid(), signal.SIGHUP)
            d = engine.tick(tick_input(0.1))
            assert not d.fallback and engine.faults.reload_failures == 1
            assert "zz-bad.clp:1:" in (engine.status().last_reload_error or "")
            (rules_copy / "zz-bad.clp").unlink()
            os.kill(os.getpid(), signal.SIGHUP)
            engine.tick(tick_input(0.2))
            assert engine.faults.reloads == 1 and engine.last_reload_error is None
        finally:
            signal.signal(signal.SIGHUP, previous)


def test_override_marker_and_allow_override(rules_copy: Path, tmp_path: Path) -> None:
    site = tmp_path / "site"
    site.mkdir()
    rule = ("(defrule follower-formation\n"
            "  (logical (own (role follower)) (proposal (module formation) (opinion TRUE)))\n"
            "  =>\n"
            "  (assert (claim (priority 300) (source follower-formation) (module formation)\n"
            "                 (mode maintain) (in-control TRUE) (reason \"site rule\"))))\n")
    (site / "site.clp").write_text(rule)
    with pytest.raises(RuleError, match="redefines"):
        RuleEngine([rules_copy, site])
    with RuleEngine([rules_copy, site], allow_override=True) as engine:
        assert engine.tick(tick_input(0.0)).reason == "site rule"
    (site / "site.clp").write_text("; override: follower-formation\n" + rule)
    with RuleEngine([rules_copy, site]) as engine:
        assert engine.tick(tick_input(0.0)).reason == "site rule"


def test_no_decision_falls_back(tmp_path: Path) -> None:
    (tmp_path / "only.clp").write_text("(defrule idle (clock) =>)\n")
    with RuleEngine(tmp_path) as engine:
        d = engine.tick(tick_input(0.0))
    assert d.fallback and "no decision" in d.reason and engine.faults.no_decision == 1


def test_shutdown_is_idempotent_and_ticks_after_it_fail() -> None:
    engine = RuleEngine(RULES)
    engine.shutdown()
    engine.shutdown()
    with pytest.raises(RuleError, match="shut down"):
        engine.tick(tick_input(0.0))


def test_invalid_input_is_refused_with_a_clear_message() -> None:
    with RuleEngine(RULES) as engine, pytest.raises(RuleError, match="role"):
        engine.tick(tick_input(0.0, own=OwnFacts(2, role="wingman")))
    with pytest.raises(RuleError, match="hold_s"):
        RuleConfig(hold_s=math.nan)


# ------------------------------------------------------------------ garbage collector
@pytest.mark.parametrize("pause", [True, False])
def test_no_garbage_collection_inside_a_tick(monkeypatch: pytest.MonkeyPatch,
                                             pause: bool) -> None:
    import supervisor.rules.engine as engine_module

    seen: list[bool] = []

    class Probe(engine_module.Sanitiser):
        def own_row(self, own: OwnFacts) -> tuple[object, ...]:
            seen.append(gc.isenabled())  # inside the tick, before the rules run
            return super().own_row(own)

    monkeypatch.setattr(engine_module, "Sanitiser", Probe)
    assert gc.isenabled()
    with RuleEngine(RULES, gc_pause=pause) as engine:
        engine.tick(tick_input(0.0))
        assert gc.isenabled()  # back on after the tick
        with pytest.raises(RuleError):
            engine.tick(tick_input(0.1, own=OwnFacts(2, role="wingman")))
        assert gc.isenabled()  # also after a tick that raised
        gc.disable()
        try:
            engine.tick(tick_input(0.2))
            assert not gc.isenabled()  # a caller's "disabled" is left alone
        finally:
            gc.enable()
    assert seen == [not pause, not pause, False]


def test_freeze_startup_objects_takes_them_out_of_collections() -> None:
    marker: list[object] = [object()]
    assert gc.is_tracked(marker)
    try:
        frozen = freeze_startup_objects()
        # frozen objects are still freed by reference counting, so the count may have gone
        # down a little by the time it is read again (a clean-clone CI run saw 2 fewer)
        assert frozen > 1000 and frozen - 1000 <= gc.get_freeze_count() <= frozen
        assert not any(o is marker for o in gc.get_objects())  # never scanned again
    finally:
        gc.unfreeze()
    assert any(o is marker for o in gc.get_objects())


def test_rule_defaults_are_the_config_defaults() -> None:
    """One set of defaults: the rules' ``config`` fact as the rule tests see it is what a
    config without ``[timeouts]`` flies with (they differed: stale 2 s / lost 5 s against
    5 s / 15 s); under it the hold lasts until succession."""
    from pathlib import Path

    from supervisor.config import parse_config

    cfg = parse_config({"aircraft": {"name": "a", "id": 1}}, Path("<defaults>"))
    shipped = RuleConfig.from_timeouts(cfg.timeouts, cfg.low_battery_percent)
    assert RuleConfig() == shipped
    assert shipped.leader_stale_s + shipped.hold_s == shipped.leader_lost_s


def test_clipspy_is_the_pinned_version_with_the_private_names_the_engine_uses() -> None:
    """The engine uses clipspy's private modules; pyproject pins the one version they are
    known to work in, and this fails on any other (before a flight would)."""
    import importlib
    import importlib.metadata
    import re
    import tomllib
    from pathlib import Path

    pyproject = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml")
                              .read_text(encoding="utf-8"))
    (pin,) = [d for d in pyproject["project"]["dependencies"] if d.startswith("clipspy")]
    m = re.fullmatch(r"clipspy==([\d.]+)", pin)
    assert m, f"clipspy must be pinned exactly, got {pin!r}"
    assert importlib.metadata.version("clipspy") == m.group(1)
    for module, names in {"clips._clips": ("ffi", "lib"), "clips.common": ("CLIPSType",),
                          "clips.facts": ("fact_pp_string",),
                          "clips.values": ("CLIPS_VALUES", "clips_value", "python_value")
                          }.items():
        mod = importlib.import_module(module)
        assert all(hasattr(mod, n) for n in names), (module, names)
