"""Reading rule files into a CLIPS environment, with file and line for every problem.

``env.load()`` stops at the first error and does not say on which line it was, so each file
is split here into its top-level constructs (balanced parentheses, with strings and ``;``
comments respected) and each construct is built on its own, remembering where it started,
so a file with several broken constructs gets a line for each. A CLIPS message is then
reported as ``FILE:LINE:COL: defrule NAME: [CODE] message``, at the token where CLIPS stopped
reading (found by counting the tokens CLIPS echoes back); a construct CLIPS refuses is also
walked for the problems CLIPS did not get to (:mod:`supervisor.rules.lint`).

Where a ``)`` is missing, the problem is at the end of the line where it most likely went
missing (by the indentation, else the construct's last token), not where the construct
starts or where CLIPS notices (the next construct, or the end of the file). An unterminated
string is reported at its quote and the file is read on after its line. Bytes that are not
UTF-8 text are one problem naming the line and column of the first such byte.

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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import clips
from clips.routers import Router

from supervisor.errors import os_error_text
from supervisor.rules.facts import HOST_TEMPLATE_NAMES, HOST_TEMPLATES
from supervisor.rules.lint import construct_problems
from supervisor.rules.syntax import Construct, RuleProblem, Token

#: Top-level constructs a rule file may contain.
CONSTRUCTS = frozenset({
    "defrule", "deffacts", "deftemplate", "deffunction", "defglobal", "defgeneric",
    "defmethod", "defclass", "defmessage-handler", "definstances",
})

_OVERRIDE_RE = re.compile(r";+\s*override:\s*([^\s;]+(?:[\s,]+[^\s;,]+)*)", re.IGNORECASE)
_CODE_RE = re.compile(r"\[[A-Z]+[0-9]+\]")
#: Deepest nesting of parentheses given to CLIPS (real rules stay far below it).
MAX_NESTING = 500
#: Longest word or string given to CLIPS.
MAX_TOKEN = 65536
#: A name that can be passed to a CLIPS function as a symbol.
_SYMBOL_RE = re.compile(r"[^\s()\";&|~?$][^\s()\";&|~]*")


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

    Problems: an unterminated string. It is reported at its opening quote and taken to end
    at the end of its line (marked ``broken``), so the rest of the file is still read and
    checked instead of disappearing into the string, as it does in CLIPS.
    """
    tokens: list[Token] = []
    comments: list[tuple[int, str]] = []
    problems: list[RuleProblem] = []
    i, n, line, line_start = 0, len(text), first_line, 0
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
            i += 1
            line_start = i
        elif c.isspace():
            i += 1
        elif c == ";":
            j = text.find("\n", i)
            j = n if j < 0 else j
            comments.append((line, text[i:j]))
            i = j
        elif c in "()":
            tokens.append(Token(c, line, i, i - line_start + 1))
            i += 1
        elif c == '"':
            col = i - line_start + 1
            j = _string_end(text, i)
            if j < 0:
                eol = text.find("\n", i)
                eol = n if eol < 0 else eol
                problems.append(RuleProblem(
                    file, line, "unterminated string: the '\"' here is never closed (the "
                    "string would run to the end of the file)", col))
                tokens.append(Token(text[i:eol], line, i, col, broken=True))
                i = eol
                continue
            tokens.append(Token(text[i:j + 1], line, i, col))
            newlines = text.count("\n", i, j + 1)
            if newlines:
                line += newlines
                line_start = text.rfind("\n", i, j + 1) + 1
            i = j + 1
        else:
            j = i
            while j < n and not text[j].isspace() and text[j] not in '();"':
                j += 1
            tokens.append(Token(text[i:j], line, i, i - line_start + 1))
            i = j
    return tokens, comments, problems


def _string_end(text: str, start: int) -> int:
    """The offset of the quote closing the string opened at ``start``; -1 if none
    (``\\`` escapes the next character, as in CLIPS)."""
    j, n = start + 1, len(text)
    while j < n:
        if text[j] == "\\":
            j += 2
            continue
        if text[j] == '"':
            return j
        j += 1
    return -1


def split_constructs(text: str, file: str) -> SourceFile:
    """Split a rule file into its top-level constructs (see the module docstring).

    A construct still open when the next one starts (constructs do not nest) is reported
    where its ``)`` most likely went missing (:func:`_unclosed`) and the next one is read
    on its own, so one missing parenthesis costs one line and the rest is still checked.
    """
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
    stray = False  # a stray atom reported since the last construct
    for k, tok in enumerate(tokens):
        if (tok.text == "(" and depth > 0 and k + 1 < len(tokens)
                and tokens[k + 1].text.lower() in CONSTRUCTS):
            _end_unclosed(file, text, tokens[start:k], tokens[k + 1], problems, constructs)
            depth = 0
        if tok.text == "(":
            if depth == 0:
                start = k
                stray = False
            depth += 1
        elif tok.text == ")":
            if depth == 0:
                problems.append(RuleProblem(file, tok.line, "unbalanced ')' (no '(' to close)",
                                            tok.col))
                continue
            depth -= 1
            if depth == 0:
                constructs.append(_construct(file, tokens[start:k + 1], text))
        elif depth == 0 and not stray:
            stray = True
            problems.append(RuleProblem(
                file, tok.line, f"{_shown(tok.text)} outside any construct (expected "
                "'(defrule ...' or another construct)", tok.col))
    if depth > 0:
        _end_unclosed(file, text, tokens[start:], None, problems, constructs)
    return SourceFile(file, constructs, overrides, _named_strings(problems, constructs))


def _end_unclosed(file: str, text: str, body: list[Token], next_start: Token | None,
                  problems: list[RuleProblem], constructs: list[Construct]) -> None:
    """Take a construct that is not closed: its problem (:func:`_unclosed`); one holding an
    unterminated string is kept as a (broken) construct instead, so the string's problem
    can name it and it is not reported twice."""
    if any(t.broken for t in body):
        constructs.append(_construct(file, body, text))
    else:
        problems.extend(_unclosed(file, body, next_start))


def _shown(text: str, limit: int = 40) -> str:
    """``text`` quoted for a message, cut to ``limit`` characters (a 1 MB token of garbage
    must not become a 1 MB line)."""
    return repr(text if len(text) <= limit else text[:limit] + "...")


def _label(body: Sequence[Token]) -> str:
    """How a message names the construct ``body`` begins: ``defrule NAME``."""
    words = [t.text for t in body[1:3] if t.text not in "()" and not t.text.startswith('"')]
    return " ".join(_shown(w, 60).strip("'\"") for w in words) or "construct"


def _unclosed(file: str, body: Sequence[Token], next_start: Token | None) -> list[RuleProblem]:
    """The problem of a construct whose ``)`` is missing, at the place it most likely went
    missing.

    With an indentation hint (:func:`indent_hint`): after the last token before the first
    line indented as if an open form were closed; that names the form. Otherwise just
    after the construct's last token. Either way the message also says where CLIPS would
    stop (the next construct's line, or the end of the file), which is all CLIPS says.
    """
    label = _label(body)
    if next_start is not None:
        where = (f"still open when '({next_start.text}' starts on line {next_start.line} "
                 "(each construct must be closed before the next)")
    else:
        where = (f"the '(' of line {body[0].line} is never closed (still open at the end of "
                 "the file)")
    hint = indent_hint(body)
    if hint is not None:
        opened, before, after, missing = hint
        head = _form_head(body, opened)
        count = "')'" if missing == 1 else f"{missing} ')'"
        return [RuleProblem(
            file, before.end_line,
            f"{label}: missing {count} to close '({head}' of line {opened.line} col "
            f"{opened.col}: line {after.line} is indented as if it were closed; {where}",
            before.end_col)]
    last = body[-1]
    return [RuleProblem(file, last.end_line, f"{label}: missing ')': {where}", last.end_col)]


def indent_hint(body: Sequence[Token]) -> tuple[Token, Token, Token, int] | None:
    """Where indentation says an unclosed form of ``body`` ends: (its ``(``, the last token
    before it should have closed, the first token of the line indented as if it had, how
    many forms are open there). ``None`` when the indentation says nothing.

    Why: a line whose first token is at column C lies outside every form opened at column C
    or right of it; a form still open there lacks its ``)`` at the end of the line before.
    This is how a human finds the mistake, and more precise than where CLIPS stops (the
    next construct, or the first slot it does not expect). Only used on a construct known to
    be unbalanced, and not on the construct's own ``(``.
    """
    stack: list[Token] = []
    prev: Token | None = None
    for tok in body:
        if (prev is not None and tok.line > prev.end_line and tok.text != ")" and tok.col
                and len(stack) > 1):
            still_open = [o for o in stack[1:] if o.col >= tok.col]
            if still_open:
                return still_open[0], prev, tok, len(still_open)
        if tok.text == "(":
            stack.append(tok)
        elif tok.text == ")" and stack:
            stack.pop()
        prev = tok
    return None


def _form_head(body: Sequence[Token], opened: Token) -> str:
    """The first word after the ``(`` token ``opened`` (e.g. ``own`` of ``(own (id ?i))``)."""
    for k, tok in enumerate(body):
        if tok is opened:
            nxt = body[k + 1] if k + 1 < len(body) else None
            return _shown(nxt.text, 30).strip("'\"") if nxt and nxt.text not in "()" else ""
    return ""


def _named_strings(problems: list[RuleProblem], constructs: list[Construct],
                   ) -> list[RuleProblem]:
    """``problems`` with each unterminated string named by the construct it is in; such a
    construct is marked ``broken`` (not built: its rest is inside the string)."""
    where = {(t.line, t.col): c for c in constructs for t in c.tokens if t.broken}
    for c in where.values():
        c.broken = True
    out = []
    for p in problems:
        holder = where.get((p.line, p.col))
        if holder is not None and p.message.startswith("unterminated string"):
            p = RuleProblem(p.file, p.line, f"{holder.label}: {p.message}", p.col)
        out.append(p)
    return out


def _construct(file: str, body: list[Token], text: str) -> Construct:
    kind = body[1].text if len(body) > 1 else ""
    name = body[2].text if len(body) > 2 and body[2].text not in "()" else ""
    if kind == "defmessage-handler" and len(body) > 3:
        name = f"{body[2].text} {body[3].text}"
    span = text[body[0].pos:body[-1].pos + len(body[-1].text)]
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


def error_token(construct: Construct, echo: str, message: str = "") -> Token:
    """The token where CLIPS stopped, from the text it echoed back (its line and column).

    Some errors (type and value constraints) are found only after the whole construct was
    read, so CLIPS echoes all of it; then the first token the message quotes (a slot or
    function name) points at the place instead.
    """
    first = construct.tokens[0] if construct.tokens else Token("", construct.line)
    if not echo.strip():
        return first
    echoed, _, _ = tokenize(echo)
    count = len(echoed)
    if count == 0:
        return first
    if count >= len(construct.tokens) - 1:
        for quoted in re.findall(r"'([^']+)'", message):
            for tok in construct.tokens[3:]:
                if tok.text == quoted:
                    return tok
    return construct.tokens[min(count, len(construct.tokens)) - 1]


def error_line(construct: Construct, echo: str, message: str = "") -> int:
    """The line of the token where CLIPS stopped (:func:`error_token`)."""
    return error_token(construct, echo, message).line


def clips_problem(construct: Construct, raw: str) -> RuleProblem:
    """CLIPS's refusal of ``construct`` as a problem: at the token where CLIPS stopped,
    naming the construct (CLIPS's own message names only the file and line)."""
    message, echo = clips_message(raw)
    tok = error_token(construct, echo, message)
    return RuleProblem(construct.file, tok.line, f"{construct.label}: {message}", tok.col)


def function_checker(env: clips.Environment, router: CaptureRouter) -> Callable[[str], bool]:
    """A predicate: does ``env`` know a function (built-in, deffunction, defgeneric) of this
    name. Answers are remembered; asking is only done for constructs CLIPS refused."""
    known: dict[str, bool] = {}

    def exists(name: str) -> bool:
        if name not in known:
            known[name] = _function_exists(env, name)
            router.take_errors()
        return known[name]
    return exists


def _function_exists(env: clips.Environment, name: str) -> bool:
    for find in (env.find_function, env.find_generic):
        with contextlib.suppress(LookupError, clips.CLIPSError):
            find(name)
            return True
    if len(name) > 256 or not _SYMBOL_RE.fullmatch(name):
        return False
    try:
        env.eval(f"(get-function-restrictions {name})")  # built-ins only
    except clips.CLIPSError:
        return False
    return True


def read_rule_text(path: Path) -> tuple[str | None, RuleProblem | None]:
    """The text of a rule file, or the one-line problem why it has none (cannot be read,
    or is not UTF-8 text: a binary file says where its first non-text byte is)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        return None, RuleProblem(str(path), 0, f"cannot read: {os_error_text(exc)}")
    return decode_rule_text(data, str(path))


def decode_rule_text(data: bytes, file: str) -> tuple[str | None, RuleProblem | None]:
    """``data`` as rule source (UTF-8, a leading BOM dropped); a problem for bytes that
    are not text (not UTF-8, or a NUL byte, which CLIPS would take as the end of input)."""
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        return None, _not_text(data, exc.start, f"byte 0x{data[exc.start]:02x} is not UTF-8",
                               file)
    nul = data.find(b"\0")
    if nul >= 0:
        return None, _not_text(data, nul, "it holds a NUL byte", file)
    return text, None


def _not_text(data: bytes, offset: int, why: str, file: str) -> RuleProblem:
    line = data.count(b"\n", 0, offset) + 1
    col = offset - (data.rfind(b"\n", 0, offset) + 1) + 1
    return RuleProblem(file, line, f"not a rule file: {why} (rule files are UTF-8 text); "
                                   "nothing of it was loaded", col)


def empty_file_notes(rules: Path | Sequence[Path]) -> list[RuleProblem]:
    """A note for each rule file that defines nothing (empty, or only comments).

    Not a problem (a placeholder file is harmless and the engine loads the rest), but worth
    a line from ``rules check``: a file that was meant to hold rules and does not, e.g. a
    copy cut short, would otherwise pass in silence.
    """
    notes = []
    for path in rule_files(rules):
        text, problem = read_rule_text(path)
        if problem is not None or text is None:
            continue
        tokens, comments, _ = tokenize(text, str(path))
        if not tokens:
            what = "only comments" if comments else "nothing"
            notes.append(RuleProblem(str(path), 1, f"note: no constructs: the file holds "
                                                   f"{what}"))
    return notes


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
    is_function = function_checker(env, router)
    refused: dict[str, Construct] = {}  # templates and functions CLIPS did not build
    sources: list[tuple[Path, SourceFile | None]] = []
    for path in files:
        text, unread = read_rule_text(path)
        if text is None:
            problems.extend([unread] if unread is not None else [])
        sources.append((path, None if text is None else split_constructs(text, str(path))))
    ahead = definitions(s for _, s in sources if s is not None)
    for path, source in sources:
        if source is None:
            continue
        file_start = len(problems)
        problems.extend(source.problems)
        used_overrides: set[str] = set()
        for c in source.constructs:
            if ahead.get(c.name) is c:
                del ahead[c.name]  # from here on it is not "later"
            if c.broken:
                continue  # reported by the tokenizer
            problem = _precheck(c, defined, source.overrides, allow_override, used_overrides)
            if problem is not None:
                problems.append(problem)
                if c.kind in _DEPENDED_ON and (_namespace(c.kind), c.name.lower()) not in (
                        defined) and c.name not in HOST_TEMPLATE_NAMES:
                    refused.setdefault(c.name, c)
                continue
            try:
                env.build(c.text)
            except clips.CLIPSError:
                first = clips_problem(c, router.take_errors())
                found = _with_lint_problems(first, c, env, is_function)
                problems.extend(later_note(refused_note(p, refused), ahead) for p in found)
                if c.kind in _DEPENDED_ON:
                    refused.setdefault(c.name, c)
                continue
            router.take_errors()
            defined[(_namespace(c.kind), c.name.lower())] = c
            built.append(c)
            new = {t.name for t in env.templates()} - templates
            for name in sorted(new):
                tpl = env.find_template(name)
                if tpl.implied:
                    problems.append(later_note(refused_note(_implied_problem(c, name), refused),
                                               ahead))
            templates |= new
        for name, line in source.overrides.items():
            if name not in used_overrides and not any(
                    key[1] == name.lower() for key in defined):
                problems.append(RuleProblem(
                    str(path), line, f"override: '{name}' names no construct defined in an "
                    "earlier file"))
        problems[file_start:] = sorted(problems[file_start:], key=lambda p: (p.line, p.col))
    if not problems:
        with contextlib.suppress(clips.CLIPSError):
            env.reset()
        errors = router.take_errors()
        if errors.strip():
            message, _ = clips_message(errors)
            problems.append(RuleProblem(str(files[0].parent), 0, f"reset failed: {message}"))
    return LoadResult(problems, built, files)


#: Constructs others use by name: when one is refused, its users' problems say so.
_DEPENDED_ON = frozenset({"deftemplate", "deffunction", "defgeneric"})


def definitions(sources: Iterable[SourceFile]) -> dict[str, Construct]:
    """The first template, function and generic of each name in ``sources`` (load order):
    what a construct may use by name once it is built."""
    out: dict[str, Construct] = {}
    for source in sources:
        for c in source.constructs:
            if c.kind in _DEPENDED_ON and c.name:
                out.setdefault(c.name, c)
    return out


def later_note(problem: RuleProblem, ahead: Mapping[str, Construct]) -> RuleProblem:
    """``problem`` with a note when the unknown name it is about is defined further on (in
    a later file, or lower in this one): CLIPS builds in load order, so a use must come
    after its definition."""
    if "unknown " not in problem.message and "Missing function declaration" not in (
            problem.message):
        return problem
    for name in re.findall(r"'([^']+)'", problem.message):
        c = ahead.get(name)
        if c is not None:
            return _with_note(problem, (
                f"its {c.kind} comes later, at {_where(c, problem)} (files load in name "
                "order, constructs from the top: define it before its first use)"))
    return problem


def _where(c: Construct, problem: RuleProblem) -> str:
    """Where ``c`` is, as ``problem``'s message says it: its line, with its file if other."""
    return f"line {c.line}" if c.file == problem.file else f"{c.file}:{c.line}"


def _with_note(problem: RuleProblem, note: str) -> RuleProblem:
    """``problem`` ending in ``note``, which replaces its generic "(no deftemplate ...)"
    explanation (the note says more) and follows CLIPS's full stop."""
    base = re.sub(r" \(no [^()]*\)$", "", problem.message).rstrip(".")
    return RuleProblem(problem.file, problem.line, f"{base}: {note}", problem.col)


def refused_note(problem: RuleProblem, refused: Mapping[str, Construct]) -> RuleProblem:
    """``problem`` with a note when the name it is about belongs to a construct refused
    earlier: the author fixes that one, not this use of it (one mistake, cascading)."""
    for name in re.findall(r"'([^']+)'", problem.message):
        c = refused.get(name)
        if c is not None:
            return _with_note(problem, f"its {c.kind} at {_where(c, problem)} was refused "
                                       "(see there)")
    return problem


def _implied_problem(c: Construct, name: str) -> RuleProblem:
    """An ordered fact on a template nothing defines (CLIPS made one up for it): at the
    first place ``c`` uses it, else at ``c``."""
    at = next((t for k, t in enumerate(c.tokens[3:], 3)
               if t.text == name and c.tokens[k - 1].text == "("), c.tokens[0])
    line, col = at.line, at.col
    return RuleProblem(c.file, line, f"{c.label}: unknown template '{name}' (no deftemplate "
                                     "defines it; see the templates in rules/README.md)", col)


def _with_lint_problems(first: RuleProblem, c: Construct, env: clips.Environment,
                        is_function: Callable[[str], bool]) -> list[RuleProblem]:
    """CLIPS's (first) problem of a refused construct and every problem it did not get to
    (:func:`~supervisor.rules.lint.construct_problems`). CLIPS's message gives way to an
    unknown template found where it stopped (it says only "Syntax Error", or that the
    template's first slot is no function); a lint problem CLIPS already reported is not
    repeated."""
    templates = {t.name: frozenset(slot.name for slot in t.slots)
                 for t in env.templates() if not t.implied}
    found = construct_problems(c, templates, is_function)
    if not found:
        return [first]
    generic = "[PRNTUTIL2]" in first.message or (
        "[EXPRNPSR3]" in first.message and any(
            p.line == first.line and "unknown template" in p.message for p in found))
    out = [] if generic else [first]
    for p in found:
        if not generic and p.line == first.line and _quoted(p.message) in first.message:
            continue  # the one CLIPS reported
        out.append(p)
    return sorted(out, key=lambda p: (p.line, p.col))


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
    too_long = next((t for t in c.tokens if len(t.text) > MAX_TOKEN), None)
    if too_long is not None:
        what = "string" if too_long.text.startswith('"') else "word"
        return RuleProblem(c.file, too_long.line, (
            f"{c.label}: a {what} of {len(too_long.text)} characters (more than {MAX_TOKEN} "
            "is not given to CLIPS: no rule needs one, and CLIPS takes seconds per megabyte)"),
            too_long.col)
    too_deep = nesting_beyond(c.tokens, MAX_NESTING)
    if too_deep is not None:
        return RuleProblem(c.file, too_deep.line, (
            f"{c.label}: nested more than {MAX_NESTING} parentheses deep (not given to CLIPS, "
            "whose parser would run out of stack)"), too_deep.col)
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


def nesting_beyond(tokens: Iterable[Token], limit: int) -> Token | None:
    """The first ``(`` nested deeper than ``limit`` levels, if any (CLIPS parses forms by
    recursion in C: a deep enough nest, e.g. a 1 MB file of ``(+ 1 (+ 1 ...``, crashes the
    process instead of failing)."""
    depth = 0
    for tok in tokens:
        if tok.text == "(":
            depth += 1
            if depth > limit:
                return tok
        elif tok.text == ")":
            depth -= 1
    return None


def _asserts_claim(tokens: Iterable[Token]) -> bool:
    seq = [t.text for t in tokens]
    return any(seq[k] == "assert" and seq[k + 1] == "(" and seq[k + 2] == "claim"
               for k in range(len(seq) - 2))
