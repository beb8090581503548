"""The pieces of CLIPS source the rule tools talk about: tokens, constructs and problems.

Apart from :mod:`supervisor.rules.source` (which makes them) so that the checks working on
them (:mod:`supervisor.rules.lint`) need not import the loader.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

__all__ = ["Construct", "RuleProblem", "Token"]

#: A word of a message longer than this is cut (see :meth:`RuleProblem.__post_init__`).
MAX_WORD = 200
_LONG_WORD = re.compile(rf"\S{{{MAX_WORD + 1},}}")


def _cut(m: re.Match[str]) -> str:
    """A long word as its start, ``...`` and its last two characters (a closing quote)."""
    word = m.group(0)
    return f"{word[:MAX_WORD - 40]}...{word[-2:]}"


@dataclass(frozen=True, slots=True)
class RuleProblem:
    """One thing wrong with the rule files, shown as ``FILE:LINE:COL: message``.

    ``col`` is 1-based; 0 when the column is not known, and the problem then reads
    ``FILE:LINE: message`` (the form editors and CI annotators parse either way).
    """

    file: str
    line: int
    message: str
    col: int = 0

    def __post_init__(self) -> None:
        # a message quotes source (names, CLIPS's echo): a 1 MB word must not make a 1 MB line
        object.__setattr__(self, "message", _LONG_WORD.sub(_cut, self.message))

    def __str__(self) -> str:
        where = f"{self.line}:{self.col}" if self.col > 0 else f"{self.line}"
        return f"{self.file}:{where}: {self.message}"


@dataclass(frozen=True, slots=True)
class Token:
    """A parenthesis, string or atom of CLIPS source: its line, offset and column.

    ``pos`` is the offset of its first character in the source text, ``col`` the 1-based
    column of that character on its line (0 when not known).
    """

    text: str
    line: int
    pos: int = 0
    col: int = 0
    #: A string whose closing quote is missing (taken to end at the end of its line).
    broken: bool = False

    @property
    def end_line(self) -> int:
        """The line of its last character (a string may span lines)."""
        return self.line + self.text.count("\n")

    @property
    def end_col(self) -> int:
        """The 1-based column just after its last character (where a missing ``)`` goes)."""
        if "\n" in self.text:
            return len(self.text) - self.text.rfind("\n")
        return self.col + len(self.text) if self.col else 0


@dataclass(slots=True)
class Construct:
    """One top-level ``(def... )`` form of a rule file."""

    file: str
    line: int
    kind: str
    name: str
    text: str
    tokens: list[Token] = field(default_factory=list)
    #: True when the tokenizer already reported it broken (an unterminated string in it):
    #: it is not built, so that one mistake is not reported twice.
    broken: bool = False

    @property
    def label(self) -> str:
        """How a message names it: ``defrule NAME`` (or the kind alone without a name)."""
        return f"{self.kind} {self.name}".strip() or "construct"
