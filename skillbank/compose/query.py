"""Composition queries: Boolean formulas over stored skills.

``traverse & (interrupt | reach@3)`` combines skill references (a name, optionally pinned to a
version number or an alias with ``@``) with ``&`` (all must be satisfied) and ``|`` (any). The
query's acceptance formula ranges over the distinct references, so naming a skill twice adds
one component, not two.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

from lark import Lark, Token, Transformer, UnexpectedCharacters, UnexpectedEOF, UnexpectedInput

from skillbank.errors import QuerySyntaxError


@dataclass(frozen=True, slots=True)
class SkillRef:
    """A reference to a stored skill: ``name`` or ``name@selector`` (version or alias)."""

    name: str
    selector: str = "latest"

    def __str__(self) -> str:
        return self.name if self.selector == "latest" else f"{self.name}@{self.selector}"


@dataclass(frozen=True, slots=True)
class QueryAnd:
    operands: tuple[QueryNode, ...]


@dataclass(frozen=True, slots=True)
class QueryOr:
    operands: tuple[QueryNode, ...]


QueryNode = SkillRef | QueryAnd | QueryOr


@dataclass(frozen=True, slots=True)
class Query:
    """A parsed query: its tree and its distinct references in order of first appearance."""

    text: str
    tree: QueryNode

    @property
    def refs(self) -> tuple[SkillRef, ...]:
        seen: dict[SkillRef, None] = {}
        _collect(self.tree, seen)
        return tuple(seen)

    def acceptance_text(self) -> str:
        """The acceptance formula over component indices, e.g. ``0 & (1 | 2)``."""
        index = {ref: i for i, ref in enumerate(self.refs)}
        return _format(self.tree, index, top=True)

    @property
    def is_conjunction(self) -> bool:
        return isinstance(self.tree, QueryAnd | SkillRef) and all(
            isinstance(op, SkillRef) for op in _operands(self.tree)
        )

    def __str__(self) -> str:
        return _format(self.tree, None, top=True)


def _operands(node: QueryNode) -> tuple[QueryNode, ...]:
    return (node,) if isinstance(node, SkillRef) else node.operands


def _collect(node: QueryNode, seen: dict[SkillRef, None]) -> None:
    if isinstance(node, SkillRef):
        seen.setdefault(node, None)
        return
    for child in node.operands:
        _collect(child, seen)


def _format(node: QueryNode, index: dict[SkillRef, int] | None, *, top: bool) -> str:
    if isinstance(node, SkillRef):
        return str(node) if index is None else str(index[node])
    sep = " & " if isinstance(node, QueryAnd) else " | "
    text = sep.join(_format(child, index, top=False) for child in node.operands)
    return text if top else f"({text})"


class _ToQuery(Transformer[Token, QueryNode]):
    def ref(self, items: list[Token]) -> SkillRef:
        name = str(items[0])
        return SkillRef(name, str(items[1])) if len(items) > 1 else SkillRef(name)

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


def parse_query(text: str) -> Query:
    """Parse a composition query; raise :class:`QuerySyntaxError` with the column of the fault."""
    if not text.strip():
        raise QuerySyntaxError("empty query", text, 1)
    try:
        tree = _ToQuery().transform(_PARSER.parse(text))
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
