"""Reading rule files into a CLIPS environment, with file and line for every problem.

``env.load()`` stops at the first error and does not say on which line it was, so each file
is split here into its top-level constructs (balanced parentheses, with strings and ``;``
comments respected) and each construct is built on its own, remembering where it started.
A CLIPS message is then reported as ``FILE:LINE: [CODE] message``, the line being that of the
token where CLIPS stopped reading (found by counting the tokens CLIPS echoes back).

Checks beyond CLIPS's own:

* a template or slot that does not exist: CLIPS reports an unknown slot; an unknown template
  in a pattern or an ``assert`` silently becomes an "ordered fact" in CLIPS, which here is an
  error (the rules' facts are the documented templates, or templates the files define);
* redefinition: a construct (rule, function, facts, template, global) with the same name as
  one in an earlier file replaces it in CLIPS without a word. Here that is an error unless
  the later file says ``; override: NAME`` (or the engine is built with
  ``allow_override=True``). An ``override:`` naming nothing earlier is an error too (a typo
  would otherwise silently add a second rule);
* the supervisor's own templates (:data:`~supervisor.rules.facts.HOST_TEMPLATES`) cannot be
  redefined by a file;
* a rule that asserts a ``claim`` must do so under a ``(logical ...)`` condition, so the claim
  disappears when its reason does (otherwise a claim outlives the situation that made it).
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import clips
from clips.routers import Router

from supervisor.errors import os_error_text
from supervisor.rules.facts import HOST_TEMPLATE_NAMES, HOST_TEMPLATES
from supervisor.rules.lint import pattern_problems
from supervisor.rules.syntax import Construct, RuleProblem, Token

#: Top-level constructs a rule file may contain.
CONSTRUCTS = frozenset({
    "defrule", "deffacts", "deftemplate", "deffunction", "defglobal", "defgeneric",
    "defmethod", "defclass", "defmessage-handler", "definstances",
})

_OVERRIDE_RE = re.compile(r";+\s*override:\s*([^\s;]+(?:[\s,]+[^\s;,]+)*)", re.IGNORECASE)
_CODE_RE = re.compile(r"\[[A-Z]+[0-9]+\]")


@dataclass(slots=True)
class SourceFile:
    """A rule file split into constructs, with its ``override:`` declarations."""

    path: str
    constructs: list[Construct]
    overrides: dict[str, int]  # name -> line of the comment
    problems: list[RuleProblem]


def tokenize(text: str, file: str = "<text>", first_line: int = 1,
             ) -> tuple[list[Token], list[tuple[int, str]], list[RuleProblem]]:
    """Split CLIPS source into tokens; also return the comments (line, text).

    Problems: an unterminated string.
    """
    tokens: list[Token] = []
    comments: list[tuple[int, str]] = []
    problems: list[RuleProblem] = []
    i, n, line = 0, len(text), first_line
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            i += 1
        elif c.isspace():
            i += 1
        elif c == ";":
            j = text.find("\n", i)
            j = n if j < 0 else j
            comments.append((line, text[i:j]))
            i = j
        elif c in "()":
            tokens.append(Token(c, line, i))
            i += 1
        elif c == '"':
            start_line = line
            j = i + 1
            while j < n and text[j] != '"':
                if text[j] == "\\":
                    j += 1
                elif text[j] == "\n":
                    line += 1
                j += 1
            if j >= n:
                problems.append(RuleProblem(file, start_line, "unterminated string"))
                return tokens, comments, problems
            tokens.append(Token(text[i:j + 1], start_line, i))
            i = j + 1
        else:
            j = i
            while j < n and not text[j].isspace() and text[j] not in '();"':
                j += 1
            tokens.append(Token(text[i:j], line, i))
            i = j
    return tokens, comments, problems


def split_constructs(text: str, file: str) -> SourceFile:
    """Split a rule file into its top-level constructs (see the module docstring)."""
    problems: list[RuleProblem] = []
    overrides: dict[str, int] = {}
    constructs: list[Construct] = []
    tokens, comments, tok_problems = tokenize(text, file)
    problems.extend(tok_problems)
    for line, comment in comments:
        m = _OVERRIDE_RE.match(comment.strip())
        if m:
            for name in re.split(r"[\s,]+", m.group(1).strip()):
                if name:
                    overrides[name] = line
    depth = 0
    start = 0
    for k, tok in enumerate(tokens):
        if (tok.text == "(" and depth > 0 and k + 1 < len(tokens)
                and tokens[k + 1].text.lower() in CONSTRUCTS):
            # Constructs do not nest: the open one lacks its ')'. Say where it was last seen
            # and go on with the new one, so the rest of the file is checked too.
            problems.append(_unclosed(file, tokens[start:k], tok, tokens[k + 1].text))
            depth = 0
        if tok.text == "(":
            if depth == 0:
                start = k
            depth += 1
        elif tok.text == ")":
            if depth == 0:
                problems.append(RuleProblem(file, tok.line, "unbalanced ')' (no '(' to close)"))
                continue
            depth -= 1
            if depth == 0:
                body = tokens[start:k + 1]
                constructs.append(_construct(file, body, text))
        elif depth == 0:
            problems.append(RuleProblem(
                file, tok.line, f"{tok.text!r} outside any construct (expected '(defrule ...' "
                "or another construct)"))
    if depth > 0:
        problems.append(RuleProblem(
            file, tokens[start].line, "'(' is never closed (missing ')' at end of construct)"))
    return SourceFile(file, constructs, overrides, problems)


def _unclosed(file: str, body: list[Token], next_start: Token, keyword: str) -> RuleProblem:
    """The problem of a construct still open when the next one starts: reported at its
    last line (where the ')' most likely went missing), naming both."""
    what = " ".join(t.text for t in body[1:3] if t.text not in "()") or "construct"
    return RuleProblem(file, body[-1].line,
                       f"{what}: missing ')': still open when '({keyword}' starts on line "
                       f"{next_start.line} (each construct must be closed before the next)")


def _construct(file: str, body: list[Token], text: str) -> Construct:
    kind = body[1].text if len(body) > 1 else ""
    name = body[2].text if len(body) > 2 and body[2].text not in "()" else ""
    if kind == "defmessage-handler" and len(body) > 3:
        name = f"{body[2].text} {body[3].text}"
    span = text[body[0].pos:body[-1].pos + 1]
    return Construct(file, body[0].line, kind.lower(), name, span, list(body))


class CaptureRouter(Router):
    """Takes every CLIPS message (errors, warnings, printout, watch) away from the terminal.

    Priority 45 puts it above clipspy's own error router, so CLIPS never writes to the
    process's stderr; the host decides what reaches the log.
    """

    def __init__(self) -> None:
        super().__init__("supervisor-capture", 45)
        self.errors: list[str] = []
        self.warnings: list[str] = []
        self.output: list[str] = []

    def query(self, name: str) -> bool:
        return name in ("stderr", "stdwrn", "stdout", "t")

    def write(self, name: str, message: str) -> None:
        if name == "stderr":
            self.errors.append(message)
        elif name == "stdwrn":
            self.warnings.append(message)
        else:
            self.output.append(message)

    def take_errors(self) -> str:
        """The error text written since the last call, as one line per CLIPS message."""
        text = "".join(self.errors)
        self.errors.clear()
        return text

    def take_output(self) -> str:
        """The printout/watch text written since the last call."""
        text = "".join(self.output)
        self.output.clear()
        return text


def clips_message(raw: str) -> tuple[str, str]:
    """Split CLIPS's error text into (message, echoed source after ``ERROR:``)."""
    text = raw.strip("\n")
    echo = ""
    if "ERROR:" in text:
        text, _, echo = text.partition("ERROR:")
    message = " ".join(part.strip() for part in text.strip().splitlines() if part.strip())
    return message or "CLIPS rejected the construct", echo


def error_line(construct: Construct, echo: str, message: str = "") -> int:
    """The line of the token where CLIPS stopped, from the text it echoed back.

    Some errors (type and value constraints) are found only after the whole construct was
    read, so CLIPS echoes all of it; then the first token the message quotes (a slot or
    function name) points at the line instead.
    """
    if not echo.strip():
        return construct.line
    echoed, _, _ = tokenize(echo)
    count = len(echoed)
    if count == 0:
        return construct.line
    if count >= len(construct.tokens) - 1:
        for quoted in re.findall(r"'([^']+)'", message):
            for tok in construct.tokens[3:]:
                if tok.text == quoted:
                    return tok.line
    index = min(count, len(construct.tokens)) - 1
    return construct.tokens[index].line


def new_environment() -> tuple[clips.Environment, CaptureRouter]:
    """A CLIPS environment with the supervisor's templates and a capturing router."""
    env = clips.Environment()
    router = CaptureRouter()
    env.add_router(router)
    source = split_constructs(HOST_TEMPLATES, "<supervisor templates>")
    for construct in source.constructs:
        env.build(construct.text)
    router.take_errors()
    return env, router


def rule_files(rules: Path | Sequence[Path]) -> list[Path]:
    """The ``*.clp`` files of one or more rule directories, in load order.

    Directories in the order given, files within each by name (so ``00-*.clp`` loads first).
    A path that is a file is taken as it is.
    """
    dirs = [rules] if isinstance(rules, str | Path) else list(rules)
    files: list[Path] = []
    for d in dirs:
        d = Path(d)
        if d.is_file():
            files.append(d)
        elif d.is_dir():
            files.extend(sorted(p for p in d.glob("*.clp") if p.is_file()))
    return files


@dataclass(slots=True)
class LoadResult:
    """What loading rule files produced."""

    problems: list[RuleProblem]
    constructs: list[Construct]
    files: list[Path]

    @property
    def rules(self) -> list[Construct]:
        """The defrules, in load order (later overrides replace earlier ones)."""
        seen: dict[str, Construct] = {}
        for c in self.constructs:
            if c.kind == "defrule":
                seen[c.name] = c
        return list(seen.values())


def load_rules(env: clips.Environment, router: CaptureRouter,
               rules: Path | Sequence[Path], *, allow_override: bool = False) -> LoadResult:
    """Build every construct of the rule files into ``env``; return every problem found.

    ``env`` must come from :func:`new_environment`. The environment is reset at the end (so
    the ``deffacts`` are asserted) when nothing was wrong.
    """
    files = rule_files(rules)
    problems: list[RuleProblem] = []
    built: list[Construct] = []
    if not files:
        where = rules if isinstance(rules, str | Path) else ", ".join(map(str, rules))
        problems.append(RuleProblem(str(where), 0, "no rule files (*.clp) found"))
        return LoadResult(problems, built, files)
    defined: dict[tuple[str, str], Construct] = {}
    templates = {t.name for t in env.templates()}
    for path in files:
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            problems.append(RuleProblem(str(path), 0, f"cannot read: {os_error_text(exc)}"))
            continue
        except UnicodeDecodeError as exc:
            problems.append(RuleProblem(str(path), 0, f"cannot read: {exc}"))
            continue
        source = split_constructs(text, str(path))
        file_start = len(problems)
        problems.extend(source.problems)
        used_overrides: set[str] = set()
        for c in source.constructs:
            problem = _precheck(c, defined, source.overrides, allow_override, used_overrides)
            if problem is not None:
                problems.append(problem)
                continue
            try:
                env.build(c.text)
            except clips.CLIPSError:
                message, echo = clips_message(router.take_errors())
                first = RuleProblem(c.file, error_line(c, echo, message), message)
                problems.extend(_with_pattern_problems(first, c, env))
                continue
            router.take_errors()
            defined[(_namespace(c.kind), c.name.lower())] = c
            built.append(c)
            new = {t.name for t in env.templates()} - templates
            for name in sorted(new):
                tpl = env.find_template(name)
                if tpl.implied:
                    problems.append(RuleProblem(
                        c.file, c.line,
                        f"{c.kind} {c.name}: unknown template '{name}' (no deftemplate "
                        "defines it; see the templates in rules/README.md)"))
            templates |= new
        for name, line in source.overrides.items():
            if name not in used_overrides and not any(
                    key[1] == name.lower() for key in defined):
                problems.append(RuleProblem(
                    str(path), line, f"override: '{name}' names no construct defined in an "
                    "earlier file"))
        problems[file_start:] = sorted(problems[file_start:], key=lambda p: p.line)
    if not problems:
        with contextlib.suppress(clips.CLIPSError):
            env.reset()
        errors = router.take_errors()
        if errors.strip():
            message, _ = clips_message(errors)
            problems.append(RuleProblem(str(files[0].parent), 0, f"reset failed: {message}"))
    return LoadResult(problems, built, files)


def _with_pattern_problems(first: RuleProblem, c: Construct,
                           env: clips.Environment) -> list[RuleProblem]:
    """CLIPS's (first) problem of a refused construct and every pattern problem it did not
    get to (:mod:`supervisor.rules.lint`); CLIPS's bare "Syntax Error" gives way to the
    unknown template it was about."""
    templates = {t.name: frozenset(slot.name for slot in t.slots)
                 for t in env.templates() if not t.implied}
    found = pattern_problems(c, templates)
    if not found:
        return [first]
    generic = "[PRNTUTIL2]" in first.message
    out = [] if generic else [first]
    for p in found:
        if not generic and p.line == first.line and _quoted(p.message) in first.message:
            continue  # the one CLIPS reported
        out.append(p)
    return sorted(out, key=lambda p: p.line)


def _quoted(message: str) -> str:
    """The last '...' quoted name of a lint message (the slot, or the template)."""
    parts = message.split("'")
    return f"'{parts[-2]}'" if len(parts) >= 3 else message


def _namespace(kind: str) -> str:
    # CLIPS keeps one name space per construct type
    return kind


def _precheck(c: Construct, defined: dict[tuple[str, str], Construct],
              overrides: dict[str, int], allow_override: bool,
              used_overrides: set[str]) -> RuleProblem | None:
    if c.kind not in CONSTRUCTS:
        shown = c.text.split("\n", 1)[0][:40]
        return RuleProblem(c.file, c.line, f"expected a construct such as (defrule ...), found "
                                           f"{shown!r}")
    if not c.name:
        return RuleProblem(c.file, c.line, f"{c.kind} without a name")
    if c.kind == "deftemplate" and c.name in HOST_TEMPLATE_NAMES:
        return RuleProblem(c.file, c.line, f"deftemplate '{c.name}' is defined by the "
                                           "supervisor and cannot be redefined (see "
                                           "rules/README.md)")
    if c.kind == "defmethod":
        return None
    key = (_namespace(c.kind), c.name.lower())
    earlier = defined.get(key)
    if earlier is not None:
        if earlier.file == c.file:
            return RuleProblem(c.file, c.line, f"{c.kind} '{c.name}' is defined twice in this "
                                               f"file (first at line {earlier.line})")
        if c.name in overrides:
            used_overrides.add(c.name)
        elif not allow_override:
            return RuleProblem(c.file, c.line, (
                f"{c.kind} '{c.name}' redefines the one at {earlier.file}:{earlier.line}; add "
                f"the comment '; override: {c.name}' to this file if that is meant"))
    if c.kind == "defrule" and _asserts_claim(c.tokens) and not any(
            t.text == "logical" for t in c.tokens):
        return RuleProblem(c.file, c.line, (
            f"rule '{c.name}' asserts a claim without a (logical ...) condition; the claim "
            "would outlive its reason (see rules/README.md)"))
    return None


def _asserts_claim(tokens: Iterable[Token]) -> bool:
    seq = [t.text for t in tokens]
    return any(seq[k] == "assert" and seq[k + 1] == "(" and seq[k + 2] == "claim"
               for k in range(len(seq) - 2))
