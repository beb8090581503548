"""Every problem of a construct CLIPS refused, not only the first.

CLIPS stops at the first error of a construct, and for a pattern on an unknown template that
has slots it says only "Syntax Error: Check appropriate syntax for defrule" (in an
``assert`` or a ``deffacts``: "Missing function declaration" for the first slot). When CLIPS
refuses a construct, :func:`construct_problems` walks it and names each fact (pattern,
``assert``ed fact, ``deffacts`` fact) on a template no ``deftemplate`` defines, each slot its
template lacks, and each call of a function that does not exist, with the line and column of
each, so an author fixes them all in one go.

Pure: works on the tokens :mod:`supervisor.rules.source` made, on the templates known so far
(name -> slot names) and on a predicate saying which function names exist.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from supervisor.rules.syntax import Construct, RuleProblem, Token

__all__ = ["construct_problems", "pattern_problems"]

#: Deeper forms than this are not walked (no recursion limit to hit on hostile input).
MAX_DEPTH = 200

#: Conditional elements that hold other patterns.
_GROUPS = frozenset({"not", "and", "or", "exists", "forall", "logical"})
#: Conditional elements that are not patterns on facts.
_NOT_PATTERNS = frozenset({"test", "declare", "object"})


@dataclass(slots=True)
class _Node:
    """A parenthesised form: its opening token and its items (atoms and forms)."""

    open: Token
    items: list[Token | _Node] = field(default_factory=list)

    @property
    def head(self) -> str | None:
        first = self.items[0] if self.items else None
        return first.text if isinstance(first, Token) else None


def _tree(tokens: list[Token]) -> _Node | None:
    stack: list[_Node] = []
    root: _Node | None = None
    for tok in tokens:
        if tok.text == "(":
            node = _Node(tok)
            if stack:
                stack[-1].items.append(node)
            else:
                root = node
            stack.append(node)
        elif tok.text == ")":
            if not stack:
                return None
            stack.pop()
        elif stack:
            stack[-1].items.append(tok)
    return root


def pattern_problems(construct: Construct,
                     templates: Mapping[str, frozenset[str]]) -> list[RuleProblem]:
    """Patterns of ``construct`` (a defrule) on unknown templates, and slots unknown to
    their template, in source order."""
    root = _tree(construct.tokens)
    if root is None or construct.kind != "defrule":
        return []
    problems: list[RuleProblem] = []
    lhs: list[Token | _Node] = []
    for item in root.items[2:]:  # after 'defrule NAME'
        if isinstance(item, Token) and item.text == "=>":
            break
        lhs.append(item)
    for item in lhs:
        if isinstance(item, _Node):
            _element(construct, item, templates, problems)
    return problems


def _name_token(node: _Node) -> Token:
    """Where a message about a form points: at its first word (the template, slot or
    function name, where CLIPS points too), else at its ``(``."""
    first = node.items[0] if node.items else None
    return first if isinstance(first, Token) else node.open


def _unknown_template(c: Construct, node: _Node, head: str) -> RuleProblem:
    at = _name_token(node)
    return RuleProblem(
        c.file, at.line,
        f"{c.label}: unknown template '{head}' (no deftemplate defines it; see the "
        "templates in rules/README.md)", at.col)


def _element(c: Construct, node: _Node, templates: Mapping[str, frozenset[str]],
             problems: list[RuleProblem], depth: int = 0) -> None:
    head = node.head
    if head is None or head in _NOT_PATTERNS or depth > MAX_DEPTH:
        return
    if head in _GROUPS:
        for item in node.items[1:]:
            if isinstance(item, _Node):
                _element(c, item, templates, problems, depth + 1)
        return
    slots = _slot_forms(node)
    known = templates.get(head)
    if known is None:
        if slots:  # an ordered fact cannot have (slot ...) fields
            problems.append(_unknown_template(c, node, head))
        return
    problems.extend(p for p in (_missing_slot(c, head, known, f) for f in slots) if p)


def _missing_slot(c: Construct, template: str, slots: frozenset[str],
                  form: _Node) -> RuleProblem | None:
    """The problem of a ``(slot ...)`` form naming a slot ``template`` lacks, if it does."""
    name = form.head
    if name is None or name in slots:
        return None
    at = _name_token(form)
    shown = ", ".join(sorted(slots)) or "none"
    return RuleProblem(c.file, at.line, f"{c.label}: template '{template}' has no slot "
                                        f"'{name}' (its slots: {shown})", at.col)


def _slot_forms(node: _Node) -> list[_Node]:
    """The ``(slot ...)`` fields of a pattern: forms not part of a ``:(...)``/``=(...)``
    constraint."""
    out: list[_Node] = []
    prev: Token | _Node | None = None
    for item in node.items[1:]:
        if isinstance(item, _Node):
            constraint = isinstance(prev, Token) and prev.text.endswith((":", "="))
            if not constraint:
                out.append(item)
        prev = item
    return out


#: Forms whose own head is no function call: ``switch``'s cases.
_STRUCTURAL = frozenset({"case", "default"})
#: Functions whose arguments after the first ``skip`` are ``(slot value...)`` forms.
_SLOT_ARGS = {"modify": 1, "duplicate": 1, "make-instance": 0, "initialize-instance": 1,
              "modify-instance": 1, "message-modify-instance": 1, "duplicate-instance": 1,
              "message-duplicate-instance": 1, "active-modify-instance": 1,
              "active-duplicate-instance": 1, "active-make-instance": 0,
              "active-message-modify-instance": 1, "active-message-duplicate-instance": 1}


def construct_problems(construct: Construct, templates: Mapping[str, frozenset[str]],
                       is_function: Callable[[str], bool]) -> list[RuleProblem]:
    """Every fact on an unknown template, unknown slot and call of an unknown function in
    ``construct`` (a defrule, deffacts or deffunction), in source order.

    ``is_function(name)`` says whether CLIPS knows a function (built-in, deffunction or
    defgeneric) of that name. A fact ``(foo (x 1))`` on an unknown template is named as
    such (CLIPS would say only that ``x`` is no function); an ordered fact ``(foo 1)`` is
    left to the loader, which sees the template CLIPS made up for it.
    """
    root = _tree(construct.tokens)
    if root is None:
        return []
    own = construct.name if construct.kind in ("deffunction", "defgeneric") else ""
    known = _Known(templates, is_function, own, {})
    problems: list[RuleProblem] = []
    if construct.kind == "defrule":
        problems.extend(pattern_problems(construct, templates))
        lhs, rhs = _sides(root)
        known = _Known(templates, is_function, own, fact_bindings(root))
        for node in lhs:
            _lhs_calls(construct, node, known, problems)
        for node in rhs:
            _calls(construct, node, known, problems)
    elif construct.kind == "deffacts":
        for item in root.items[2:]:
            if isinstance(item, _Node):
                _fact(construct, item, known, problems)
    elif construct.kind == "deffunction":
        body = [i for i in root.items[2:] if isinstance(i, _Node)][1:]  # after (?params)
        for node in body:
            _calls(construct, node, known, problems)
    return sorted(problems, key=lambda p: (p.line, p.col))


@dataclass(frozen=True, slots=True)
class _Known:
    """What exists: templates (-> slots), functions, and the construct's own name."""

    templates: Mapping[str, frozenset[str]]
    is_function: Callable[[str], bool]
    own: str
    bindings: Mapping[str, str]  # ?f -> the template of the pattern ?f <- (...)

    def function(self, name: str) -> bool:
        return name == self.own or self.is_function(name)


def _sides(root: _Node) -> tuple[list[_Node], list[_Node]]:
    """A defrule's conditions and actions (the forms before and after ``=>``)."""
    lhs: list[_Node] = []
    rhs: list[_Node] = []
    side = lhs
    for item in root.items[2:]:
        if isinstance(item, Token) and item.text == "=>":
            side = rhs
        elif isinstance(item, _Node):
            side.append(item)
    return lhs, rhs


def _is_symbol(text: str | None) -> bool:
    """A name a function could have (not a variable, string or number)."""
    if not text or text[0] in '?"' or text.startswith("$?"):
        return False
    try:
        float(text)
    except ValueError:
        return True
    return False


def _lhs_calls(c: Construct, node: _Node, known: _Known, problems: list[RuleProblem],
               depth: int = 0) -> None:
    """Function calls in conditions: a ``(test ...)``, and ``:(...)``/``=(...)``
    constraints of patterns."""
    if depth > MAX_DEPTH:
        return
    if node.head == "test":
        for item in node.items[1:]:
            if isinstance(item, _Node):
                _calls(c, item, known, problems, depth + 1)
        return
    prev: Token | _Node | None = None
    for item in node.items:
        if isinstance(item, _Node):
            if isinstance(prev, Token) and prev.text.endswith((":", "=")):
                _calls(c, item, known, problems, depth + 1)
            else:
                _lhs_calls(c, item, known, problems, depth + 1)
        prev = item


def _calls(c: Construct, node: _Node, known: _Known, problems: list[RuleProblem],
           depth: int = 0) -> None:
    """A function call and what it holds: its name must exist; ``assert``ed facts and the
    slot forms of ``modify`` and the like are checked as facts and slots."""
    if depth > MAX_DEPTH:
        return
    head = node.head
    args = [i for i in node.items[1:] if isinstance(i, _Node)]
    if head == "assert":
        for fact in args:
            _fact(c, fact, known, problems, depth + 1)
        return
    if head is not None and _is_symbol(head) and head not in _STRUCTURAL and not (
            known.function(head)):
        at = _name_token(node)
        problems.append(RuleProblem(
            c.file, at.line, f"{c.label}: unknown function '{head}' (no built-in "
            "function, deffunction or defgeneric of that name)", at.col))
    if head in ("modify", "duplicate") and len(node.items) > 1:
        target = node.items[1]
        template = known.bindings.get(target.text) if isinstance(target, Token) else None
        if template is not None:
            _slot_names(c, template, [i for i in node.items[2:] if isinstance(i, _Node)],
                        known, problems)
    skip = _SLOT_ARGS.get(head or "")
    for k, item in enumerate(node.items[1:]):
        if not isinstance(item, _Node):
            continue
        if skip is not None and k >= skip:  # a (slot value...) form: check its values
            for value in item.items[1:]:
                if isinstance(value, _Node):
                    _calls(c, value, known, problems, depth + 2)
        else:
            _calls(c, item, known, problems, depth + 1)


def _fact(c: Construct, fact: _Node, known: _Known, problems: list[RuleProblem],
          depth: int = 0) -> None:
    """A fact of an ``assert`` or a ``deffacts``: its template, slots and the calls in its
    values."""
    head = fact.head
    if head is None:
        return
    slots = known.templates.get(head)
    forms = [i for i in fact.items[1:] if isinstance(i, _Node)]
    if slots is None:
        # An ordered fact may hold calls, (data (+ 1 2)); a first form whose head is no
        # function means (slot value) fields on a template that does not exist.
        if forms and _is_symbol(forms[0].head) and not known.function(forms[0].head or ""):
            problems.append(_unknown_template(c, fact, head))
            return
        for form in forms:
            _calls(c, form, known, problems, depth + 1)
        return
    _slot_names(c, head, forms, known, problems)
    for form in forms:
        for value in form.items[1:]:
            if isinstance(value, _Node):
                _calls(c, value, known, problems, depth + 2)


def _slot_names(c: Construct, template: str, forms: list[_Node], known: _Known,
                problems: list[RuleProblem]) -> None:
    """Each ``(slot ...)`` form naming a slot ``template`` (a known one) lacks."""
    slots = known.templates.get(template)
    if slots is not None:
        problems.extend(p for p in (_missing_slot(c, template, slots, f) for f in forms) if p)


def fact_bindings(rule: _Node) -> dict[str, str]:
    """The fact-address variables of a rule and their patterns' templates
    (``?f <- (request ...)`` -> ``{"?f": "request"}``), also inside ``logical`` and the
    like, so a ``modify ?f`` can be checked against its template. (``<-`` appears in
    conditions only.)"""
    out: dict[str, str] = {}
    todo = [rule]
    while todo:
        items = todo.pop().items
        for k, item in enumerate(items):
            if isinstance(item, _Node):
                todo.append(item)
                continue
            var = items[k - 1] if k > 0 else None
            pattern = items[k + 1] if k + 1 < len(items) else None
            if (item.text == "<-" and isinstance(var, Token) and isinstance(pattern, _Node)
                    and pattern.head is not None):
                out[var.text] = pattern.head
    return out
