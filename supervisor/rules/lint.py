"""Every pattern problem of a rule CLIPS refused, not only the first.

CLIPS stops at the first error of a construct, and for a pattern on an unknown template that
has slots it says only "Syntax Error: Check appropriate syntax for defrule". When CLIPS
refuses a ``defrule``, :func:`pattern_problems` walks its left-hand side and names each
pattern on a template no ``deftemplate`` defines and each slot its template lacks, with the
line of each, so an author fixes them all in one go.

Pure: works on the tokens :mod:`supervisor.rules.source` made and on the templates known so
far (name -> slot names).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from supervisor.rules.syntax import Construct, RuleProblem, Token

__all__ = ["pattern_problems"]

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


def _element(c: Construct, node: _Node, templates: Mapping[str, frozenset[str]],
             problems: list[RuleProblem]) -> None:
    head = node.head
    if head is None or head in _NOT_PATTERNS:
        return
    if head in _GROUPS:
        for item in node.items[1:]:
            if isinstance(item, _Node):
                _element(c, item, templates, problems)
        return
    slots = _slot_forms(node)
    known = templates.get(head)
    if known is None:
        if slots:  # an ordered fact cannot have (slot ...) fields
            problems.append(RuleProblem(
                c.file, node.open.line,
                f"defrule {c.name}: unknown template '{head}' (no deftemplate defines it; "
                "see the templates in rules/README.md)"))
        return
    for form in slots:
        name = form.head
        if name is not None and name not in known:
            shown = ", ".join(sorted(known)) or "none"
            problems.append(RuleProblem(
                c.file, form.open.line,
                f"defrule {c.name}: template '{head}' has no slot '{name}' (its slots: "
                f"{shown})"))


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
