"""The pieces of CLIPS source the rule tools talk about: tokens, constructs and problems.

Apart from :mod:`supervisor.rules.source` (which makes them) so that the checks working on
them (:mod:`supervisor.rules.lint`) need not import the loader.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Construct", "RuleProblem", "Token"]


@dataclass(frozen=True, slots=True)
class RuleProblem:
    """One thing wrong with the rule files, shown as ``FILE:LINE: message``."""

    file: str
    line: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.message}"


@dataclass(frozen=True, slots=True)
class Token:
    """A parenthesis, string or atom of CLIPS source, and its line."""

    text: str
    line: int
    pos: int = 0


@dataclass(slots=True)
class Construct:
    """One top-level ``(def... )`` form of a rule file."""

    file: str
    line: int
    kind: str
    name: str
    text: str
    tokens: list[Token] = field(default_factory=list)
