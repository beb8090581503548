"""``supervisor rules explain`` for a test case's step: the input facts, every claim and the
rule that asserted it, and why the winner won (priority; the tie-break of select-decision)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from supervisor.cli.main import main
from supervisor.errors import RuleError
from supervisor.rules.explain import explain_case

RULES = Path(__file__).resolve().parents[1] / "rules"
CASES = RULES / "tests" / "arbitration.toml"
EMERGENCY = "emergency space: collision avoidance alone"


def test_explain_names_every_claim_and_why_the_highest_priority_won() -> None:
    e = explain_case(RULES, CASES, EMERGENCY)
    assert e.winner == "emergency-collision-avoidance"
    assert [c.source for c in e.claims][:2] == ["emergency-collision-avoidance",
                                               "personal-blend-formation"]
    assert [c.priority for c in e.claims] == sorted((c.priority for c in e.claims),
                                                    reverse=True)
    assert "nothing-to-do" in {c.source for c in e.claims}
    assert e.why == "highest priority 800; next personal-blend-formation at 500"
    assert {t for t, _ in e.inputs} >= {"clock", "own", "peer", "proposal", "link"}
    assert any(t == "peer" and s["zone"] == "emergency" for t, s in e.inputs)
    assert "emergency-collision-avoidance" in e.fired


def test_explain_says_a_tie_is_broken_by_the_source_name(tmp_path: Path) -> None:
    rules = tmp_path / "rules"
    shutil.copytree(RULES, rules)
    (rules / "zz-site.clp").write_text(
        '(defrule aaa-site-formation\n'
        '  (logical (own (role follower)) (proposal (module formation) (opinion TRUE)))\n'
        '  =>\n'
        '  (assert (claim (priority 800) (source aaa-site-formation) (module formation)\n'
        '                 (mode maintain) (in-control TRUE) (w-formation 1.0)\n'
        '                 (reason "site: formation first"))))\n')
    e = explain_case(rules, CASES, EMERGENCY)
    assert e.winner == "aaa-site-formation"
    assert "tied with emergency-collision-avoidance" in e.why
    assert "sorts first" in e.why


def test_explain_a_step_of_a_timer_case() -> None:
    cases = RULES / "tests" / "failsafe.toml"
    text = cases.read_text()
    name = next(ln.split("=", 1)[1].strip().strip('"') for ln in text.splitlines()
                if ln.startswith("name = ") and "loiter" in ln)
    first = explain_case(RULES, cases, name, 1)
    last = explain_case(RULES, cases, name)
    assert first.now < last.now
    assert "step 1 of case" in first.where


def test_cli_explain_json_and_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rules", "explain", "--case", str(CASES), "--name", EMERGENCY, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["winner"] == "emergency-collision-avoidance"
    won = [c["source"] for c in data["claims"] if c["won"]]
    assert won == ["emergency-collision-avoidance"]
    assert data["decision"]["module"] == "collision_avoidance"
    assert main(["rules", "explain", "--case", str(CASES), "--name", EMERGENCY]) == 0
    text = capsys.readouterr().out
    assert "WINS   800  emergency-collision-avoidance" in text
    assert "input facts:" in text and "(peer (id 1) (distance 8) (zone emergency)" in text


def test_explain_unknown_case_or_step_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(RuleError, match="no case named 'nope'"):
        explain_case(RULES, CASES, "nope")
    with pytest.raises(RuleError, match=r"has 1 step\(s\), not 3"):
        explain_case(RULES, CASES, EMERGENCY, 3)
    assert main(["rules", "explain", "--case", str(CASES)]) == 2
    assert "--case needs --name" in capsys.readouterr().err
    assert main(["rules", "explain"]) == 2
