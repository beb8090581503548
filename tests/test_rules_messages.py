"""``rules check`` messages that point at the mistake (issue 11, item 9).

Each problem is one line ``FILE:LINE:COL: message`` naming the construct; a missing
parenthesis is reported where it went missing, an unknown template by its name, every
problem of a file at once, and bad input (binary, empty, huge) as a line, not a traceback.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from supervisor.cli.main import main
from supervisor.rules.authoring import check_rules
from supervisor.rules.source import empty_file_notes, indent_hint, split_constructs, tokenize
from supervisor.rules.syntax import RuleProblem


def _check(tmp_path: Path, text: str | bytes, name: str = "a.clp") -> list[str]:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return [str(p).removeprefix(f"{path}:") for p in check_rules(path)]


# (a) a missing parenthesis --------------------------------------------------------------

def test_a_paren_missing_at_the_end_of_the_last_construct_is_reported_at_its_last_line(
        tmp_path: Path) -> None:
    # before: ":2: '(' is never closed" (the line the rule starts on); CLIPS 6.4: line 6 (EOF)
    out = _check(tmp_path, "; header\n(defrule a\n  (own (id ?i))\n  =>\n"
                           "  (printout t ?i crlf)\n")
    assert out == ["5:23: defrule a: missing ')': the '(' of line 2 is never closed (still "
                   "open at the end of the file)"]


def test_a_paren_missing_inside_a_rule_is_found_by_the_indentation(tmp_path: Path) -> None:
    # before: ":6: defrule a: missing ')': still open when '(defrule' starts on line 8";
    # CLIPS 6.4: "Line 4: Invalid slot 'leader' not defined in ... deftemplate 'own'"
    out = _check(tmp_path, "; header\n(defrule a\n  (own (id ?i)\n  (leader (id ?j))\n  =>\n"
                           "  (printout t ?i crlf))\n\n"
                           "(defrule b (own (id ?j)) => (printout t ?j crlf))\n")
    assert out == ["3:15: defrule a: missing ')' to close '(own' of line 3 col 3: line 4 is "
                   "indented as if it were closed; still open when '(defrule' starts on line 8 "
                   "(each construct must be closed before the next)"]


def test_two_missing_parens_at_one_place_are_counted(tmp_path: Path) -> None:
    out = _check(tmp_path, "(defrule a\n  (not (own (id ?i)\n  (clock)\n  =>)\n")
    assert len(out) == 1
    assert out[0].startswith("2:20: defrule a: missing 2 ')' to close '(not' of line 2 col 3")


def test_indent_hint_needs_a_line_left_of_an_open_form() -> None:
    tokens, _, _ = tokenize("(defrule a\n  (own (id ?i)\n    (x 1))\n  =>)\n")
    assert indent_hint(tokens) is None  # (x 1) is indented inside (own: no hint
    tokens, _, _ = tokenize("(defrule a\n  (own (id ?i)\n  (x 1))\n  =>\n")
    hint = indent_hint(tokens)
    assert hint is not None
    opened, before, after, missing = hint
    assert (opened.line, opened.col, before.text, after.line, missing) == (2, 3, ")", 3, 1)


def test_tokens_have_columns_also_after_a_string_spanning_lines() -> None:
    tokens, _, problems = tokenize('(a "x\ny" b)\n  (c)')
    assert problems == []
    assert [(t.text, t.line, t.col) for t in tokens] == [
        ("(", 1, 1), ("a", 1, 2), ('"x\ny"', 1, 4), ("b", 2, 4), (")", 2, 5), ("(", 3, 3),
        ("c", 3, 4), (")", 3, 5)]
    assert (tokens[2].end_line, tokens[2].end_col) == (2, 3)


def test_cli_prints_one_line_per_problem_with_line_and_column(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "a.clp"
    bad.write_text("(defrule a\n  (own (id ?i))\n  =>\n  (printout t ?i crlf)\n\n"
                   "(defrule b (own (idd ?j)) => (printout t ?j crlf))\n")
    assert main(["rules", "check", str(bad)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"{bad}:4:23: defrule a: missing ')': still open when '(defrule' starts on line 6 "
        "(each construct must be closed before the next)",
        f"{bad}:6:18: defrule b: [TMPLTDEF1] Invalid slot 'idd' not defined in corresponding "
        "deftemplate 'own'.",
        "2 problem(s)"]


# (b) an unknown template ----------------------------------------------------------------

def test_an_unknown_template_in_an_assert_or_deffacts_is_named(tmp_path: Path) -> None:
    # before (and CLIPS): "[EXPRNPSR3] Missing function declaration for 'x'." for both
    out = _check(tmp_path, "(defrule a\n  (own (id ?i))\n  =>\n  (assert (foo (x 1))))\n"
                           "(deffacts f\n  (foo (x 1)))\n")
    assert out == [
        "4:12: defrule a: unknown template 'foo' (no deftemplate defines it; see the "
        "templates in rules/README.md)",
        "6:4: deffacts f: unknown template 'foo' (no deftemplate defines it; see the "
        "templates in rules/README.md)"]


def test_an_unknown_template_in_a_pattern_names_rule_line_and_column(tmp_path: Path) -> None:
    # CLIPS: "[PRNTUTIL2] Syntax Error: Check appropriate syntax for defrule."
    out = _check(tmp_path, "(defrule watch\n  (own (id ?i))\n  (not (foo (x 1)))\n  =>)\n")
    assert out == ["3:9: defrule watch: unknown template 'foo' (no deftemplate defines it; "
                   "see the templates in rules/README.md)"]


def test_an_unknown_ordered_fact_is_named_where_it_is_used(tmp_path: Path) -> None:
    out = _check(tmp_path, "(defrule r\n  (own (id ?i))\n  =>\n  (assert (oops ?i)))\n")
    assert out == ["4:12: defrule r: unknown template 'oops' (no deftemplate defines it; see "
                   "the templates in rules/README.md)"]


def test_bad_slots_of_asserted_facts_are_all_named(tmp_path: Path) -> None:
    out = _check(tmp_path, "(defrule r\n  (own (id ?i))\n  =>\n"
                           "  (assert (request (kind change-leader) (valu 1) (wat 2))))\n")
    assert [o.split(": ", 2)[:2] for o in out] == [["4:42", "defrule r"],
                                                   ["4:51", "defrule r"]]
    assert "Invalid slot 'valu'" in out[0]
    assert "template 'request' has no slot 'wat'" in out[1]


# (c) every problem, not the first -------------------------------------------------------

def test_every_problem_of_a_file_is_reported_also_inside_one_rule_and_after_a_string(
        tmp_path: Path) -> None:
    # before: lines 2, 5 ("'(' is never closed") and 8; the unknown function of rule a and
    # the bad slot of rule c (inside the unterminated string for CLIPS) were not reported
    out = _check(tmp_path, '(defrule a\n  (own (colour ?i))\n  =>\n  (nofn ?i))\n'
                           '(defrule b\n  (own (id ?i))\n  =>\n  (printout t "oops crlf))\n'
                           '(defrule c (own (idd 1)) =>)\n')
    assert out == [
        "2:9: defrule a: [TMPLTDEF1] Invalid slot 'colour' not defined in corresponding "
        "deftemplate 'own'.",
        "4:4: defrule a: unknown function 'nofn' (no built-in function, deffunction or "
        "defgeneric of that name)",
        "8:15: defrule b: unterminated string: the '\"' here is never closed (the string "
        "would run to the end of the file)",
        "9:18: defrule c: [TMPLTDEF1] Invalid slot 'idd' not defined in corresponding "
        "deftemplate 'own'."]


def test_two_broken_rules_give_two_lines(tmp_path: Path) -> None:
    out = _check(tmp_path, "(defrule a (own (colour 1)) =>)\n(defrule ok (own) =>)\n"
                           "(defrule b (own) => (nofn))\n")
    assert [o.split(": ")[:2] for o in out] == [["1:18", "defrule a"], ["3:22", "defrule b"]]


def test_known_functions_and_special_forms_are_not_called_unknown(tmp_path: Path) -> None:
    # the rule is refused (bad slot on line 2), so the lint walks the whole of it
    out = _check(tmp_path, """(deffunction twice-helper (?x) ?x)
(deffunction twice (?x) (* 2 (twice-helper ?x)))
(defrule r
  (own (colour ?c))
  (test (> (twice 1) 0))
  (clock (now ?t&:(> ?t 0)))
  ?f <- (request (kind ?k))
  =>
  (if (> ?t 1) then (bind ?y 1) else (bind ?y 2))
  (switch ?k (case change-leader then (printout t x crlf)) (default (printout t y crlf)))
  (loop-for-count (?i 1 3) do (printout t ?i crlf))
  (progn$ (?v (create$ 1 2)) (printout t ?v crlf))
  (modify ?f (value (twice 2)))
  (assert (data (+ 1 2))))
""")
    assert [o.split(": ")[:2] for o in out] == [["4:9", "defrule r"]]
    assert "colour" in out[0]


def test_a_use_of_a_refused_construct_says_so(tmp_path: Path) -> None:
    out = _check(tmp_path, "(deffunction twice (?x) (* 2 (helper ?x)))\n"
                           "(defrule r (own (colour ?c)) => (printout t (twice 1) crlf))\n")
    assert out == [
        "1:31: deffunction twice: [EXPRNPSR3] Missing function declaration for 'helper'.",
        "2:18: defrule r: [TMPLTDEF1] Invalid slot 'colour' not defined in corresponding "
        "deftemplate 'own'.",
        "2:46: defrule r: unknown function 'twice': its deffunction at line 1 was refused "
        "(see there)"]


def test_a_construct_after_a_broken_one_is_still_checked_with_what_was_built(
        tmp_path: Path) -> None:
    (tmp_path / "00-defs.clp").write_text("(deftemplate site (slot zone))\n")
    (tmp_path / "10-use.clp").write_text(
        "(defrule a (site (zone ?z)) => (nofn))\n(defrule b (site (zoen ?z)) =>)\n")
    problems = check_rules(tmp_path)
    assert [(Path(p.file).name, p.line) for p in problems] == [("10-use.clp", 1),
                                                                ("10-use.clp", 2)]
    assert "'nofn'" in problems[0].message and "'zoen'" in problems[1].message


# bad input: a line, never a traceback ---------------------------------------------------

@pytest.mark.parametrize(("data", "expect"), [
    (bytes(range(256)) * 64, "2:118: not a rule file: byte 0x80 is not UTF-8 (rule files are "
                             "UTF-8 text); nothing of it was loaded"),
    (b"(defrule a (own) =>)\n\x00\x01\x02", "2:1: not a rule file: it holds a NUL byte"),
    (b"x" * 1_000_000, "1:1: 'xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...' outside any "
                       "construct"),
    (b"(" * 1_000_000, "1:1000001: construct: missing ')': the '(' of line 1 is never closed"),
    (b"(defrule a " + b"(not " * 400 + b"(own)" + b")" * 400 + b" => (nofn))",
     "defrule a: "),
    # CLIPS takes seconds per megabyte of one word (12 s for this one)
    (b"(defrule a (own) => (" + b"x" * 1_000_000 + b"))",
     "1:22: defrule a: a word of 1000000 characters (more than 65536 is not given to CLIPS"),
    (b"(defrule " + b"x" * 1_000_000 + b" (own) =>)",
     "1:10: defrule " + "x" * 160 + "...x: a word of 1000000 characters"),
    # CLIPS's parser would crash the process (a segmentation fault) on this one
    (b"(defrule a (own) => " + b"(+ 1 " * 200_000 + b"1" + b")" * 200_001,
     "1:2516: defrule a: nested more than 500 parentheses deep (not given to CLIPS"),
])
def test_bad_input_is_one_clear_line(tmp_path: Path, data: bytes, expect: str,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bad.clp"
    path.write_bytes(data)
    assert main(["rules", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert lines[-1].endswith("problem(s)")
    assert all(len(line) < 400 for line in lines)
    assert any(line.startswith(f"{path}:") and expect in line for line in lines), lines


def test_a_1mb_file_of_rules_checks(tmp_path: Path) -> None:
    rule = "(defrule r{k} (own (id ?i)) => (printout t ?i crlf))\n"
    text = "".join(rule.format(k=k) for k in range(2500))  # about 130 kB of rules ...
    text += ";" + "c" * 1_000_000 + "\n"  # ... and a 1 MB comment
    text += "(defrule last (own (idd ?i)) =>)\n"
    out = _check(tmp_path, text)
    assert out == ["2502:21: defrule last: [TMPLTDEF1] Invalid slot 'idd' not defined in "
                   "corresponding deftemplate 'own'."]


@pytest.mark.parametrize(("text", "what"), [("", "nothing"), ("  \n\n", "nothing"),
                                            ("; only\n;; comments\n", "only comments")])
def test_a_file_that_defines_nothing_checks_with_a_note(
        tmp_path: Path, text: str, what: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "empty.clp"
    path.write_text(text)
    assert check_rules(path) == []
    assert empty_file_notes(path) == [
        RuleProblem(str(path), 1, f"note: no constructs: the file holds {what}")]
    assert main(["rules", "check", str(path)]) == 0
    captured = capsys.readouterr()
    assert captured.err == f"{path}:1: note: no constructs: the file holds {what}\n"
    assert captured.out == "rules OK\n"


def test_a_bom_is_not_a_problem(tmp_path: Path) -> None:
    assert _check(tmp_path, "\ufeff(defrule a (own) =>)\n".encode()) == []


def test_a_stray_run_of_words_is_one_problem() -> None:
    source = split_constructs("(defrule a (own) =>)\nthis is not clips\n", "x.clp")
    assert [str(p) for p in source.problems] == [
        "x.clp:2:1: 'this' outside any construct (expected '(defrule ...' or another "
        "construct)"]


def test_the_readme_example_of_rules_check_output_is_what_it_says(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    readme = (Path(__file__).resolve().parents[1] / "rules" / "README.md").read_text()
    section = readme.split("### What `rules check` says", 1)[1]
    source = section.split("```lisp\n", 1)[1].split("```", 1)[0]
    shown = section.split("```text\n", 1)[1].split("```", 1)[0]
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "lead.clp").write_text(source)
    monkeypatch.chdir(tmp_path)
    assert main(["rules", "check", "site/"]) == 2
    assert capsys.readouterr().err == shown


def test_the_lint_finds_nothing_in_the_shipped_rules() -> None:
    # every construct CLIPS builds must also pass the lint, or a refused rule would get
    # problems that are not there (special forms taken for unknown functions, ...)
    from supervisor.rules.lint import construct_problems
    from supervisor.rules.source import function_checker, load_rules, new_environment

    env, router = new_environment()
    loaded = load_rules(env, router, Path(__file__).resolve().parents[1] / "rules")
    assert loaded.problems == []
    templates = {t.name: frozenset(s.name for s in t.slots) for t in env.templates()
                 if not t.implied}
    is_function = function_checker(env, router)
    assert len(loaded.constructs) > 30
    for c in loaded.constructs:
        assert construct_problems(c, templates, is_function) == [], c.name


def test_uses_of_a_refused_template_say_so(tmp_path: Path) -> None:
    out = _check(tmp_path, "(deftemplate site (slot zone) (slot zone))\n"
                           "(defrule a (site) =>)\n(defrule b (site (zone 1)) =>)\n")
    assert [o.split(": ")[:2] for o in out] == [["1:37", "deftemplate site"],
                                                ["2:13", "defrule a"], ["3:13", "defrule b"]]
    assert out[1:] == [f"{at}: unknown template 'site': its deftemplate at line 1 was "
                       "refused (see there)" for at in ("2:13: defrule a", "3:13: defrule b")]


def test_every_bad_slot_of_a_modify_is_named(tmp_path: Path) -> None:
    # CLIPS: only 'bogus'
    out = _check(tmp_path, "(defrule m\n  (logical ?f <- (request (kind ?k)))\n  =>\n"
                           "  (modify ?f (bogus 1) (value 2) (wrong 3)))\n")
    assert [o.split(": ", 2)[:2] for o in out] == [["4:15", "defrule m"],
                                                   ["4:35", "defrule m"]]
    assert "Invalid slot 'bogus'" in out[0]
    assert "template 'request' has no slot 'wrong'" in out[1]


def test_a_use_of_a_construct_refused_before_clips_says_so(tmp_path: Path) -> None:
    deep = "(+ 1 " * 600 + "1" + ")" * 600
    out = _check(tmp_path, f"(deffunction f (?x) {deep})\n(defrule r (own (colour ?c)) => (f 1))\n")
    assert len(out) == 3
    assert "nested more than 500" in out[0]
    assert out[2] == "2:34: defrule r: unknown function 'f': its deffunction at line 1 was " \
                     "refused (see there)"


def test_a_use_before_its_definition_says_where_the_definition_is(tmp_path: Path) -> None:
    (tmp_path / "00-use.clp").write_text("(defrule a (site (zone ?z)) => (twice 1))\n")
    (tmp_path / "10-defs.clp").write_text("(deftemplate site (slot zone))\n"
                                          "(deffunction twice (?x) (* 2 ?x))\n")
    problems = [str(p) for p in check_rules(tmp_path)]
    defs = tmp_path / "10-defs.clp"
    assert problems == [
        f"{tmp_path / '00-use.clp'}:1:13: defrule a: unknown template 'site': its deftemplate "
        f"comes later, at {defs}:1 (files load in name order, constructs from the top: "
        "define it before its first use)",
        f"{tmp_path / '00-use.clp'}:1:33: defrule a: unknown function 'twice': its "
        f"deffunction comes later, at {defs}:2 (files load in name order, constructs from the "
        "top: define it before its first use)"]


def test_a_use_above_its_definition_in_one_file_says_so(tmp_path: Path) -> None:
    out = _check(tmp_path, "(defrule a (own) => (twice 1))\n(deffunction twice (?x) ?x)\n")
    assert out == ["1:22: defrule a: [EXPRNPSR3] Missing function declaration for 'twice': "
                   "its deffunction comes later, at line 2 (files load in name order, "
                   "constructs from the top: define it before its first use)"]
