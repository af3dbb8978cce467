"""Acceptance conditions of product automata: positive Boolean formulas over component indices.

This is the one representation of a composition's AND/OR structure. A parsed query builds it
(:meth:`skillbank.compose.query.Query.acceptance`), the product automaton decides its states'
status with it, the policy package stores it as JSON (:meth:`Acceptance.to_json`) and the
downloaded runtime reads it back (:meth:`Acceptance.from_json`) and decides status with the same
:meth:`Acceptance.status`. It uses the standard library only, so the runtime can import it.

``Acceptance.all(3)`` is ``0 & 1 & 2`` (every component done), ``Acceptance.any(3)`` is
``0 | 1 | 2``; ``Acceptance.parse("0 & (1 | 2)")`` and ``Acceptance.tree(("&", 0, ("|", 1, 2)))``
build nested ones. Being positive (no negation) makes the value monotone in the components, so
"can still be accepted" and "already accepted for good" are decided by two evaluations.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from skillbank.bounds import MAX_NESTING_DEPTH
from skillbank.errors import AutomatonError
from skillbank.relevance import relevant_components

_TOKEN = re.compile(r"\s*(?:(\d+)|(&&|\|\||[&|()]))")


@dataclass(frozen=True, slots=True)
class Acceptance:
    """A positive Boolean formula over component indices.

    ``op`` is ``"var"`` (then ``index`` names the component), ``"and"`` or ``"or"`` (then
    ``children`` are the operands).
    """

    op: str
    index: int = -1
    children: tuple[Acceptance, ...] = ()

    # -- construction ---------------------------------------------------------------------
    @staticmethod
    def var(index: int) -> Acceptance:
        """Component ``index`` accepted (a leaf); refuses a negative or non-int index."""
        if not isinstance(index, int) or isinstance(index, bool) or index < 0:
            raise AutomatonError(f"a component index must be a non-negative int, got {index!r}")
        return Acceptance("var", index)

    @staticmethod
    def all(n: int) -> Acceptance:
        """Every one of ``n`` components accepted (conjunction)."""
        return Acceptance._junction("and", [Acceptance.var(i) for i in range(_count(n))])

    @staticmethod
    def any(n: int) -> Acceptance:
        """At least one of ``n`` components accepted (disjunction)."""
        return Acceptance._junction("or", [Acceptance.var(i) for i in range(_count(n))])

    @staticmethod
    def _junction(op: str, children: Sequence[Acceptance]) -> Acceptance:
        if not children:
            raise AutomatonError(f"an '{op}' acceptance needs at least one operand")
        return children[0] if len(children) == 1 else Acceptance(op, children=tuple(children))

    @staticmethod
    def tree(node: object) -> Acceptance:
        """From nested tuples/lists: an int, or ``("&" | "and" | "|" | "or", operand, ...)``."""
        if isinstance(node, Acceptance):
            return node
        if isinstance(node, int) and not isinstance(node, bool):
            return Acceptance.var(node)
        if isinstance(node, tuple | list) and node and isinstance(node[0], str):
            ops = {"&": "and", "and": "and", "|": "or", "or": "or"}
            op = ops.get(node[0])
            if op is None:
                raise AutomatonError(f"unknown acceptance operator {node[0]!r}; use '&' or '|'")
            return Acceptance._junction(op, [Acceptance.tree(child) for child in node[1:]])
        raise AutomatonError(f"not an acceptance tree: {node!r}")

    @staticmethod
    def from_json(doc: Any) -> Acceptance:
        """From the JSON form :meth:`to_json` writes: an int, or ``["&" | "|", child, ...]``.

        Stricter than :meth:`tree`: only that form, with at least two operands per junction,
        nested at most :data:`~skillbank.bounds.MAX_NESTING_DEPTH` deep (it comes from files).
        """
        return _from_json(doc, 0)

    @staticmethod
    def parse(text: str) -> Acceptance:
        """Parse ``"0 & (1 | 2)"`` (``&`` binds tighter than ``|``; ``&&`` and ``||`` too)."""
        return _Parser(text).parse()

    # -- forms ----------------------------------------------------------------------------
    def to_json(self) -> Any:
        """``0 & (1 | 2)`` as ``["&", 0, ["|", 1, 2]]`` (what the policy package stores)."""
        if self.op == "var":
            return self.index
        return ["&" if self.op == "and" else "|", *(child.to_json() for child in self.children)]

    def format(self, leaf: Callable[[int], str] = str) -> str:
        """The formula as text with each component written by ``leaf`` (its index by default).

        Every junction is parenthesised, so any ``leaf`` text that is itself a formula keeps
        its meaning: ``acc.format(lambda i: f"({specs[i]})")`` is the task's TLTL text.
        """
        if self.op == "var":
            return leaf(self.index)
        sep = " & " if self.op == "and" else " | "
        return "(" + sep.join(child.format(leaf) for child in self.children) + ")"

    # -- queries --------------------------------------------------------------------------
    def indices(self) -> frozenset[int]:
        """The component indices the formula names."""
        if self.op == "var":
            return frozenset({self.index})
        return frozenset().union(*(child.indices() for child in self.children))

    def check(self, n_components: int) -> None:
        """Raise AutomatonError if the formula names a component that does not exist."""
        missing = sorted(i for i in self.indices() if i >= n_components)
        if missing:
            raise AutomatonError(
                f"the acceptance formula {self} names component(s) {missing}, but the product "
                f"has {n_components} component(s) (indices 0..{n_components - 1})"
            )

    def evaluate(self, values: Sequence[bool]) -> bool:
        """The formula's value when component ``i`` is ``values[i]``."""
        if self.op == "var":
            return bool(values[self.index])
        if self.op == "and":
            return all(child.evaluate(values) for child in self.children)
        return any(child.evaluate(values) for child in self.children)

    def evaluate_mask(self, mask: int) -> bool:
        """:meth:`evaluate` with component ``i`` true iff bit ``i`` of ``mask`` is set."""
        return _evaluate_mask(self, mask)

    def status(self, n: int, final_mask: int, trap_mask: int) -> Status:
        """The product's status when bit ``i`` of the masks says component ``i`` is final/trapped.

        Final when the formula holds with the final components true, a trap when it fails even
        with every component that is not trapped true; the relevant components of a state that
        is neither.
        """
        trap = not _evaluate_mask(self, ((1 << n) - 1) & ~trap_mask)
        final = not trap and _evaluate_mask(self, final_mask)
        relevant = () if final or trap else _relevant(self, n, final_mask, trap_mask)
        return Status(final, trap, relevant)

    def relevant(self, n: int, final_mask: int, trap_mask: int) -> tuple[int, ...]:
        """Components whose outcome can still change the formula's value.

        Component ``i`` is relevant iff it is undecided (neither final nor trapped) and some
        outcome of the other undecided components makes the value depend on ``i``.
        """
        return _relevant(self, n, final_mask, trap_mask)

    def __str__(self) -> str:
        if self.op == "var":
            return str(self.index)
        sep = " & " if self.op == "and" else " | "
        parts = [f"({c})" if c.op not in ("var", self.op) else str(c) for c in self.children]
        return sep.join(parts)


@dataclass(frozen=True, slots=True)
class Status:
    """Whether a product state is final or a trap, and its relevant components otherwise."""

    final: bool
    trap: bool
    relevant: tuple[int, ...]

    @property
    def terminal(self) -> bool:
        """Final or trap: the episode may stop here."""
        return self.final or self.trap


def _from_json(doc: Any, depth: int) -> Acceptance:
    if depth > MAX_NESTING_DEPTH:
        raise AutomatonError(f"an acceptance tree nests more than {MAX_NESTING_DEPTH} levels")
    if isinstance(doc, int) and not isinstance(doc, bool):
        return Acceptance.var(doc)
    if isinstance(doc, list) and len(doc) >= 3 and doc[0] in ("&", "|"):
        op = "and" if doc[0] == "&" else "or"
        return Acceptance(op, children=tuple(_from_json(child, depth + 1) for child in doc[1:]))
    raise AutomatonError(f"malformed acceptance tree: {doc!r:.80}")


def _count(n: object) -> int:
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise AutomatonError(f"the number of components must be a positive int, got {n!r}")
    return n


@lru_cache(maxsize=65536)
def _evaluate_mask(acc: Acceptance, mask: int) -> bool:
    if acc.op == "var":
        return bool((mask >> acc.index) & 1)
    if acc.op == "and":
        return all(_evaluate_mask(child, mask) for child in acc.children)
    return any(_evaluate_mask(child, mask) for child in acc.children)


@lru_cache(maxsize=65536)
def _relevant(acc: Acceptance, n: int, final_mask: int, trap_mask: int) -> tuple[int, ...]:
    undecided = [i for i in range(n) if not (final_mask >> i) & 1 and not (trap_mask >> i) & 1]
    named = acc.indices()
    undecided = [i for i in undecided if i in named]
    return relevant_components(undecided, lambda mask: _evaluate_mask(acc, final_mask | mask))


class _Parser:
    """Recursive descent: expr := term ('|' term)*; term := atom ('&' atom)*."""

    def __init__(self, text: str) -> None:
        if not isinstance(text, str):
            raise AutomatonError(f"an acceptance formula must be text, got {type(text).__name__}")
        self.text = text
        self.tokens: list[tuple[str, int]] = []
        pos = 0
        while pos < len(text):
            if text[pos:].strip() == "":
                break
            m = _TOKEN.match(text, pos)
            if not m:
                raise self._error(
                    "unexpected character", pos + len(text[pos:]) - len(text[pos:].lstrip())
                )
            token = m.group(1) or m.group(2)
            self.tokens.append(
                (token.replace("&&", "&").replace("||", "|"), m.start(m.lastindex or 0))
            )
            pos = m.end()
        self.i = 0

    def _error(self, message: str, pos: int) -> AutomatonError:
        return AutomatonError(
            f"bad acceptance formula: {message} at column {pos + 1}:\n{self.text}\n{' ' * pos}^"
        )

    def _peek(self) -> str | None:
        return self.tokens[self.i][0] if self.i < len(self.tokens) else None

    def _pos(self) -> int:
        return self.tokens[self.i][1] if self.i < len(self.tokens) else len(self.text)

    def parse(self) -> Acceptance:
        node = self._expr()
        if self._peek() is not None:
            raise self._error(f"unexpected {self._peek()!r}", self._pos())
        return node

    def _expr(self) -> Acceptance:
        parts = [self._term()]
        while self._peek() == "|":
            self.i += 1
            parts.append(self._term())
        return Acceptance._junction("or", parts)

    def _term(self) -> Acceptance:
        parts = [self._atom()]
        while self._peek() == "&":
            self.i += 1
            parts.append(self._atom())
        return Acceptance._junction("and", parts)

    def _atom(self) -> Acceptance:
        token = self._peek()
        if token is None:
            raise self._error("unexpected end of formula", self._pos())
        if token == "(":
            self.i += 1
            node = self._expr()
            if self._peek() != ")":
                raise self._error("expected ')'", self._pos())
            self.i += 1
            return node
        if token.isdigit():
            self.i += 1
            return Acceptance.var(int(token))
        raise self._error(f"expected a component index or '(', got {token!r}", self._pos())
