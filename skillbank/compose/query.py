"""Composition queries: Boolean formulas over stored skills.

``traverse & (interrupt | reach@3)`` combines skill references (a name, optionally pinned to a
version number or an alias with ``@``) with ``&`` (all must be satisfied) and ``|`` (any). The
query's acceptance formula ranges over the distinct references, so naming a skill twice adds
one component, not two.

Parentheses may nest at most :data:`~skillbank.bounds.MAX_NESTING_DEPTH` deep and a version
number must fit a database integer (:data:`~skillbank.bounds.MAX_DB_INT`); either excess is a
:class:`QuerySyntaxError` at its column, before anything else reads the query.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

from lark import (
    Lark,
    Token,
    Transformer_NonRecursive,
    UnexpectedCharacters,
    UnexpectedEOF,
    UnexpectedInput,
)
from lark.exceptions import VisitError

from skillbank.acceptance import Acceptance
from skillbank.bounds import MAX_NESTING_DEPTH, db_int
from skillbank.errors import InvalidRequestError, QuerySyntaxError


@dataclass(frozen=True, slots=True)
class SkillRef:
    """A reference to a stored skill: ``name`` or ``name@selector`` (version or alias)."""

    name: str
    selector: str = "latest"

    def __str__(self) -> str:
        return self.name if self.selector == "latest" else f"{self.name}@{self.selector}"


@dataclass(frozen=True, slots=True)
class QueryAnd:
    """``a & b & ...``: every operand's skill must accept."""

    operands: tuple[QueryNode, ...]


@dataclass(frozen=True, slots=True)
class QueryOr:
    """``a | b | ...``: at least one operand's skill must accept."""

    operands: tuple[QueryNode, ...]


QueryNode = SkillRef | QueryAnd | QueryOr


@dataclass(frozen=True, slots=True)
class Query:
    """A parsed query: its tree and its distinct references in order of first appearance."""

    text: str
    tree: QueryNode

    @property
    def refs(self) -> tuple[SkillRef, ...]:
        """The distinct references in order of first appearance (component ``i`` is ``refs[i]``)."""
        seen: dict[SkillRef, None] = {}
        _collect(self.tree, seen)
        return tuple(seen)

    def acceptance(self) -> Acceptance:
        """The acceptance formula over component indices (``refs[i]`` is component ``i``).

        ``a & (b | a)`` gives ``0 & (1 | 0)``: a reference named twice is one component.
        """
        index = {ref: i for i, ref in enumerate(self.refs)}
        return _acceptance(self.tree, index)

    @property
    def is_conjunction(self) -> bool:
        """Whether the query is one reference or a flat ``&`` of references."""
        return isinstance(self.tree, QueryAnd | SkillRef) and all(
            isinstance(op, SkillRef) for op in _operands(self.tree)
        )

    def __str__(self) -> str:
        return _format(self.tree, top=True)


def _operands(node: QueryNode) -> tuple[QueryNode, ...]:
    return (node,) if isinstance(node, SkillRef) else node.operands


def _collect(node: QueryNode, seen: dict[SkillRef, None]) -> None:
    if isinstance(node, SkillRef):
        seen.setdefault(node, None)
        return
    for child in node.operands:
        _collect(child, seen)


def _acceptance(node: QueryNode, index: dict[SkillRef, int]) -> Acceptance:
    if isinstance(node, SkillRef):
        return Acceptance.var(index[node])
    op = "and" if isinstance(node, QueryAnd) else "or"
    return Acceptance(op, children=tuple(_acceptance(child, index) for child in node.operands))


def _format(node: QueryNode, *, top: bool) -> str:
    if isinstance(node, SkillRef):
        return str(node)
    sep = " & " if isinstance(node, QueryAnd) else " | "
    text = sep.join(_format(child, top=False) for child in node.operands)
    return text if top else f"({text})"


class _ToQuery(Transformer_NonRecursive[Token, QueryNode]):
    """Parse tree to query nodes, iteratively (the tree is as deep as the parentheses)."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.text = text

    def ref(self, items: list[Token]) -> SkillRef:
        name = str(items[0])
        if len(items) == 1:
            return SkillRef(name)
        selector = items[1]
        if str(selector).isdigit():
            try:
                db_int(str(selector), "version number")
            except InvalidRequestError as exc:
                raise QuerySyntaxError(exc.message, self.text, selector.column or 1) from None
        return SkillRef(name, str(selector))

    def and_(self, items: list[QueryNode]) -> QueryNode:
        return _flatten(QueryAnd, items)

    def or_(self, items: list[QueryNode]) -> QueryNode:
        return _flatten(QueryOr, items)


def _flatten(kind: type[QueryAnd] | type[QueryOr], items: list[QueryNode]) -> QueryNode:
    if len(items) == 1:
        return items[0]
    flat: list[QueryNode] = []
    for item in items:
        flat.extend(item.operands if isinstance(item, kind) else (item,))
    return kind(tuple(flat))


_GRAMMAR = resources.files("skillbank.compose").joinpath("query.lark").read_text()
_PARSER = Lark(_GRAMMAR, parser="lalr", maybe_placeholders=False)


def _check_nesting(text: str) -> None:
    """Refuse parentheses nested deeper than the shared bound, at the first one too deep."""
    depth = 0
    for column, char in enumerate(text, 1):
        if char == "(":
            depth += 1
            if depth > MAX_NESTING_DEPTH:
                message = f"parentheses nested more than {MAX_NESTING_DEPTH} levels deep"
                raise QuerySyntaxError(message, text, column)
        elif char == ")":
            depth -= 1


def parse_query(text: str) -> Query:
    """Parse a composition query; raise :class:`QuerySyntaxError` with the column of the fault."""
    if not text.strip():
        raise QuerySyntaxError("empty query", text, 1)
    _check_nesting(text)
    try:
        tree = _ToQuery(text).transform(_PARSER.parse(text))
    except VisitError as exc:
        if isinstance(exc.orig_exc, QuerySyntaxError):
            raise exc.orig_exc from None
        raise
    except UnexpectedEOF:
        raise QuerySyntaxError("unexpected end of query", text, len(text) + 1) from None
    except UnexpectedCharacters as exc:
        char = text[exc.pos_in_stream] if exc.pos_in_stream is not None else "?"
        raise QuerySyntaxError(f"unexpected character {char!r}", text, exc.column) from None
    except UnexpectedInput as exc:
        token = getattr(exc, "token", None)
        if token is None or token.type == "$END":
            raise QuerySyntaxError("unexpected end of query", text, len(text) + 1) from None
        raise QuerySyntaxError(f"unexpected {str(token)!r}", text, exc.column) from None
    return Query(text=text, tree=tree)
