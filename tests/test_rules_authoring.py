"""Authoring tools: ``supervisor rules check`` / ``test``, problems with file and line."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from supervisor.cli.main import main
from supervisor.rules.authoring import check_rules, run_rule_test_report, run_rule_tests
from supervisor.rules.facts import HOST_TEMPLATES
from supervisor.rules.source import split_constructs

RULES = Path(__file__).resolve().parents[1] / "rules"


@pytest.fixture
def rules_copy(tmp_path: Path) -> Path:
    d = tmp_path / "rules"
    shutil.copytree(RULES, d)
    return d


def test_shipped_rules_check_clean() -> None:
    assert check_rules(RULES) == []


def test_shipped_rule_cases_pass_and_cover_every_rule() -> None:
    report = run_rule_test_report(RULES)
    failed = [str(r) for r in report.results if not r.passed]
    assert failed == []
    assert report.unfired_rules == []
    assert len(report.results) >= 20
    # coverage: every shipped rule is fired by its own cases
    assert report.coverage == 1.0
    assert report.rules and all(report.fire_counts[r] > 0 for r in report.rules)
    assert all(1 <= report.case_counts[r] <= len(report.results) for r in report.rules)


@pytest.mark.parametrize(("text", "line", "message"), [
    # syntax error: CLIPS's message, line of the token where it stopped
    ("(defrule r\n  (own (id ?i))\n  =>\n  (bind ?x (+ 1 2))\n  (undefined-thing ?x))\n",
     5, "[EXPRNPSR3] Missing function declaration for 'undefined-thing'"),
    # unknown slot
    ("; comment\n(defrule r\n  (own (id ?i)\n       (colour red))\n  =>)\n",
     4, "[TMPLTDEF1] Invalid slot 'colour' not defined in corresponding deftemplate 'own'"),
    # unknown slot in an assert
    ("(defrule r\n  (clock)\n  =>\n  (assert (request (kind change-leader) (valu 1))))\n",
     4, "Invalid slot 'valu'"),
    # unknown template
    # (at the pattern that uses it, not at the rule)
    ("\n\n(defrule r\n  (nosuch 1)\n  =>)\n", 4, "defrule r: unknown template 'nosuch'"),
    # wrong type
    ("(defrule r\n  (own (role wingman))\n  =>)\n", 2, "[CSTRNCHK1]"),
    # unbalanced
    ("(defrule r (own) => ))\n", 1, "unbalanced ')'"),
    # (at the end of its last line, where the ')' goes, not where it starts)
    ("(defrule r (own)\n  =>\n", 2, "never closed"),
    ("(defrule r (own) =>)\nstray\n", 2, "'stray' outside any construct"),
    ('(defrule r (own) => (printout t "unterminated))\n', 1, "unterminated string"),
    # not a construct
    ("(assert (clock))\n", 1, "expected a construct"),
    # host templates belong to the supervisor
    ("(deftemplate own (slot id))\n", 1, "defined by the supervisor"),
    # a claim without (logical ...)
    ("(defrule r\n  (clock)\n  =>\n  (assert (claim (priority 1) (source r) (module none)"
     " (mode unattended) (in-control FALSE))))\n", 1, "without a (logical ...)"),
    # a redefinition of a shipped rule
    ("\n(defrule follower-formation (clock) =>)\n", 2,
     "redefines the one at"),
    # an override of nothing
    ("; override: no-such-rule\n(defrule mine (clock) =>)\n", 1, "names no construct"),
])
def test_check_reports_file_line_and_message(rules_copy: Path, text: str, line: int,
                                             message: str) -> None:
    bad = rules_copy / "zz-user.clp"
    bad.write_text(text)
    problems = check_rules(rules_copy)
    assert problems, "expected a problem"
    mine = [p for p in problems if p.file == str(bad)]
    assert mine, problems
    assert mine[0].line == line, mine
    assert message in mine[0].message
    assert re.match(rf"{re.escape(str(bad))}:{line}(:[1-9][0-9]*)?: ", str(mine[0])), mine[0]


def test_check_reports_every_problem_not_just_the_first(tmp_path: Path) -> None:
    (tmp_path / "a.clp").write_text(
        "(defrule a (own (colour 1)) =>)\n(defrule b (own) =>)\n(defrule c (nope) =>)\n"
        "(defrule d (own) => (nofn))\n")
    problems = check_rules(tmp_path)
    assert [p.line for p in problems] == [1, 3, 4]


def test_override_comment_is_accepted(rules_copy: Path) -> None:
    (rules_copy / "zz-user.clp").write_text(
        ";; override: nothing-to-do\n"
        "(defrule nothing-to-do (logical (clock)) =>\n"
        "  (assert (claim (priority 0) (source nothing-to-do) (module none)"
        " (mode unattended) (in-control FALSE) (reason \"site default\"))))\n")
    assert check_rules(rules_copy) == []


def test_splitter_keeps_strings_and_comments() -> None:
    src = ('; (not a construct)\n(defrule a "doc with ) paren" (own) => '
           '(printout t ";" crlf)) ; trailing\n(defrule b (own) =>)\n')
    source = split_constructs(src, "x.clp")
    assert source.problems == []
    assert [(c.name, c.line) for c in source.constructs] == [("a", 2), ("b", 3)]
    assert source.constructs[0].text.endswith('(printout t ";" crlf))')


def test_case_failure_is_reported_on_one_line(rules_copy: Path) -> None:
    (rules_copy / "tests" / "zz-wrong.toml").write_text(
        '[[case]]\nname = "wrong on purpose"\n[case.given]\n'
        'proposals = [{ module = "formation", heading = 1.0, mode = "maintain" }]\n'
        'leader = { id = 1, age = 0.1 }\n'
        '[case.expect]\nmodule = "navigation"\n')
    results = run_rule_tests(rules_copy)
    bad = [r for r in results if not r.passed]
    assert len(bad) == 1
    line = str(bad[0])
    assert re.match(r".*zz-wrong\.toml:1: FAIL wrong on purpose: module: expected "
                    r"'navigation', got 'formation'", line)


def test_bad_case_keys_are_a_failure_not_a_crash(rules_copy: Path) -> None:
    (rules_copy / "tests" / "zz-typo.toml").write_text(
        '[[case]]\nname = "typo"\n[case.given]\nown = { rol = "leader" }\n')
    bad = [r for r in run_rule_tests(rules_copy) if not r.passed]
    assert len(bad) == 1 and "unknown key(s) rol" in str(bad[0])


def test_rule_without_a_case_fails_the_test_run(rules_copy: Path) -> None:
    (rules_copy / "zz-extra.clp").write_text(
        "(defrule never-exercised (own (battery-percent ?b&:(< ?b -50.0))) =>)\n")
    report = run_rule_test_report(rules_copy)
    assert report.unfired_rules == ["never-exercised"]
    assert not report.ok


def test_cli_check(rules_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rules", "check", str(RULES)]) == 0
    (rules_copy / "zz-user.clp").write_text("(defrule r\n  (own (colour red))\n  =>)\n")
    assert main(["rules", "check", str(rules_copy)]) == 2
    err = capsys.readouterr().err
    assert (f"{rules_copy / 'zz-user.clp'}:2:9: defrule r: [TMPLTDEF1] Invalid slot 'colour'"
            in err)


def test_cli_test(rules_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["rules", "test", "--coverage", str(RULES)]) == 0
    out = capsys.readouterr().out
    assert "PASS emergency space: collision avoidance alone" in out
    assert "coverage: 41/41 rules (100 %) fired by the cases" in out
    assert "no case reaches it" not in out
    (rules_copy / "tests" / "zz-wrong.toml").write_text(
        '[[case]]\nname = "wrong"\n[case.expect]\nin_control = true\n')
    assert main(["rules", "test", "-q", str(rules_copy)]) == 1
    out = capsys.readouterr().out
    assert "FAIL wrong: in_control: expected True, got False" in out
    assert "PASS" not in out


def test_cli_test_on_rules_that_do_not_check_exits_2(
        rules_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (rules_copy / "zz-user.clp").write_text("(defrule r (own (colour red)) =>)\n")
    assert main(["rules", "test", str(rules_copy)]) == 2
    assert "zz-user.clp:1:" in capsys.readouterr().err


def test_readme_documents_every_template_and_slot() -> None:
    readme = (RULES / "README.md").read_text()
    source = split_constructs(HOST_TEMPLATES, "templates")
    for c in source.constructs:
        assert f"`{c.name}`" in readme, c.name
        toks = [t.text for t in c.tokens]
        slots = [toks[k + 1] for k, t in enumerate(toks) if t in ("slot", "multislot")]
        for slot in slots:
            assert f"`{slot}`" in readme, f"{c.name}.{slot}"


def test_readme_examples_check_and_their_case_passes(rules_copy: Path) -> None:
    readme = (RULES / "README.md").read_text()
    blocks = re.findall(r"```clips\n(.*?)```", readme, re.S)
    assert len(blocks) >= 2
    for k, block in enumerate(blocks):
        (rules_copy / f"zz-example{k}.clp").write_text(block)
    assert check_rules(rules_copy) == []
    toml = re.findall(r"```toml\n(.*?)```", readme, re.S)
    (rules_copy / "tests" / "zz-example.toml").write_text(toml[0])
    results = run_rule_tests(rules_copy, cases=[rules_copy / "tests" / "zz-example.toml"])
    assert [r.passed for r in results] == [True]


def test_cli_test_coverage_lists_the_rules_no_case_reaches(
        rules_copy: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cases = rules_copy / "tests" / "only.toml"
    cases.write_text('[[case]]\nname = "start-up"\n[case.expect]\nrule = "nothing-to-do"\n')
    assert main(["rules", "test", "--coverage", str(rules_copy), "--cases", str(cases)]) == 1
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines()
            if ln and ln.split()[0] in ("nothing-to-do", "agent-off", "select-decision")}
    assert rows["nothing-to-do"][:2] == ["1", "1"]
    assert rows["agent-off"][:2] == ["0", "0"] and "reaches" in " ".join(rows["agent-off"])
    assert "FAIL rule 'agent-off' is fired by no test case" in out
    assert "coverage: " in out and "/41 rules" in out


def test_readme_walk_through_site_rule_checks_and_its_case_passes(tmp_path: Path) -> None:
    """The "author a rule" walk-through: its rule checks beside the shipped rules, its case
    passes, and the shipped cases still pass with it loaded."""
    readme = (RULES / "README.md").read_text()
    walk = readme.split("## Author a rule", 1)[1].split("\n## ", 1)[0]
    site = tmp_path / "site"
    (site / "tests").mkdir(parents=True)
    (site / "lead.clp").write_text(re.findall(r"```clips\n(.*?)```", walk, re.S)[0])
    (site / "tests" / "lead.toml").write_text(re.findall(r"```toml\n(.*?)```", walk, re.S)[0])
    report = run_rule_test_report([RULES, site])
    assert [str(r) for r in report.results if not r.passed] == []
    assert report.unfired_rules == []
    assert report.fire_counts["low-battery-hands-over-the-lead"] >= 1


EXAMPLE_CONFIG = Path(__file__).resolve().parents[1] / "deploy" / "supervisor.toml.example"


def test_without_a_directory_check_and_test_take_the_rules_the_config_runs_with(
        rules_copy: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "supervisor.toml"
    cfg.write_text(re.sub(r'(?m)^# dir = "rules".*$', f'dir = "{rules_copy}"',
                          EXAMPLE_CONFIG.read_text()))
    assert main(["rules", "check", "--config", str(cfg)]) == 0
    assert f"rules: {rules_copy} (the rules {cfg} runs with)" in capsys.readouterr().err
    (rules_copy / "zz-user.clp").write_text("(defrule r\n  (own (colour red))\n  =>)\n")
    assert main(["rules", "check", "--config", str(cfg)]) == 2
    assert f"{rules_copy / 'zz-user.clp'}:2:" in capsys.readouterr().err
    (rules_copy / "zz-user.clp").unlink()
    assert main(["rules", "test", "-q", "--config", str(cfg)]) == 0
    assert "cases passed" in capsys.readouterr().out


def test_without_a_directory_or_an_installed_config_the_shipped_rules_are_checked(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from supervisor.cli import cmd_rules

    monkeypatch.setattr(cmd_rules, "SERVICE_CONFIG", tmp_path / "absent.toml")
    assert main(["rules", "check"]) == 0
    assert "(the shipped rules; no " in capsys.readouterr().err


def test_a_permission_error_off_root_says_to_use_sudo(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from supervisor.errors import os_error_text

    denied = PermissionError(13, "Permission denied")
    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    assert os_error_text(denied).startswith("Permission denied: needs root")
    assert "; run: sudo " in os_error_text(denied)
    monkeypatch.setattr(os, "geteuid", lambda: 0)
    assert os_error_text(denied) == "Permission denied"
    assert os_error_text(FileNotFoundError(2, "No such file")) == "No such file"


def test_a_missing_parenthesis_is_reported_where_it_went_missing_and_the_rest_is_checked(
        tmp_path: Path) -> None:
    (tmp_path / "a.clp").write_text(
        "(defrule a\n  (own (id ?i))\n  =>\n  (printout t ?i crlf)\n\n"
        "(defrule b (own (idd ?j)) => (printout t ?j crlf))\n")
    problems = check_rules(tmp_path)
    assert [(p.line, p.col, p.message.split(": ", 1)) for p in problems] == [
        (4, 23, ["defrule a", problems[0].message.split(": ", 1)[1]]),
        (6, 18, ["defrule b", "[TMPLTDEF1] Invalid slot 'idd' not defined in corresponding "
                              "deftemplate 'own'."])]
    assert "missing ')': still open when '(defrule' starts on line 6" in problems[0].message


def test_an_unknown_template_with_slots_is_named(tmp_path: Path) -> None:
    (tmp_path / "a.clp").write_text(
        "(defrule c\n  (own (id ?i))\n  (nosuch (speed 3))\n  =>\n  (printout t ?i crlf))\n")
    problems = check_rules(tmp_path)
    assert [str(p) for p in problems] == [
        f"{tmp_path / 'a.clp'}:3:4: defrule c: unknown template 'nosuch' (no deftemplate "
        "defines it; see the templates in rules/README.md)"]


def test_every_bad_slot_of_a_rule_is_reported_not_only_the_first(tmp_path: Path) -> None:
    (tmp_path / "a.clp").write_text(
        "(defrule d\n  (own (colour red))\n  (logical (not (leader (bogus 1))))\n"
        "  ?p <- (proposal (module formation) (wrong x) (opinion ?o&:(eq ?o TRUE)))\n"
        "  =>\n  (printout t x crlf))\n")
    problems = check_rules(tmp_path)
    assert [p.line for p in problems] == [2, 3, 4]
    assert "'colour'" in problems[0].message
    assert "template 'leader' has no slot 'bogus'" in problems[1].message
    assert "template 'proposal' has no slot 'wrong'" in problems[2].message
