"""Text to AST: :func:`parse` for TLTL formulas, :func:`parse_expr` for predicate expressions.

The grammar (``grammar.lark``) is LALR(1) with one shared precedence ladder for formulas and
arithmetic. The parse tree is then converted by position: a subtree in formula position must be a
formula (a bare name there is a named predicate, :class:`Atom`), a subtree inside a comparison or
a function call must be an expression (a bare name there is a :class:`FieldRef`). Every failure,
from the lexer, the parser or the conversion, becomes a :class:`SpecSyntaxError` with a 1-based
line and column.
"""

from __future__ import annotations

import functools
import logging
from importlib import resources
from typing import TYPE_CHECKING, NoReturn, cast

import lark
from lark import Token, Tree
from lark.exceptions import LarkError, UnexpectedCharacters, UnexpectedInput, UnexpectedToken

from skillbank.bounds import MAX_NESTING_DEPTH
from skillbank.errors import SpecSyntaxError, close_matches
from skillbank.spec.ast import (
    FUNCTIONS,
    Always,
    And,
    ArithOp,
    Atom,
    BinOp,
    Call,
    Compare,
    CompareOp,
    Eventually,
    Expr,
    FalseF,
    FieldRef,
    Formula,
    Implies,
    Index,
    Neg,
    Next,
    Not,
    Num,
    Or,
    Then,
    TrueF,
    Until,
)

if TYPE_CHECKING:
    from skillbank.spec.signature import StateSignature

logger = logging.getLogger(__name__)

#: Words that are operators or constants and so can never name a field or a predicate.
KEYWORDS: dict[str, str] = {
    "X": "next",
    "F": "eventually",
    "G": "always",
    "U": "until",
    "T": "then",
    "true": "the constant true",
    "false": "the constant false",
}

_KEYWORD_TOKENS = {"NEXT", "EVENTUALLY", "ALWAYS", "UNTIL", "THEN", "TRUE", "FALSE"}
_FOLLOWS_NAME = {"CMP", "PLUS", "MINUS", "TIMES", "DIVIDE", "LSQB"}
_TOKEN_NAMES = {
    "NAME": "a name",
    "NUMBER": "a number",
    "IMPLIES": "'->'",
    "OR": "'|'",
    "AND": "'&'",
    "NOT": "'!'",
    "UNTIL": "'U'",
    "THEN": "'T'",
    "NEXT": "'X'",
    "EVENTUALLY": "'F'",
    "ALWAYS": "'G'",
    "TRUE": "'true'",
    "FALSE": "'false'",
    "CMP": "a comparison",
    "PLUS": "'+'",
    "MINUS": "'-'",
    "TIMES": "'*'",
    "DIVIDE": "'/'",
    "LPAR": "'('",
    "RPAR": "')'",
    "LSQB": "'['",
    "RSQB": "']'",
    "COMMA": "','",
}
_BINARY_FORMULAS: dict[str, type[And | Or | Implies | Until | Then]] = {
    "and_": And,
    "or_": Or,
    "implies": Implies,
    "until": Until,
    "then": Then,
}
_UNARY_FORMULAS: dict[str, type[Not | Next | Eventually | Always]] = {
    "not_": Not,
    "next": Next,
    "eventually": Eventually,
    "always": Always,
}


@functools.cache
def _lark() -> lark.Lark:
    grammar = resources.files("skillbank.spec").joinpath("grammar.lark").read_text("utf-8")
    # The basic lexer (not the contextual one) so that keywords are never lexed as names.
    return lark.Lark(
        grammar, parser="lalr", lexer="basic", propagate_positions=True, maybe_placeholders=False
    )


def parse(text: str, signature: StateSignature | None = None) -> Formula:
    """Parse a TLTL formula; with ``signature``, also check its names, indices and shapes.

    :raises SpecSyntaxError: text that does not parse (with line, column and a caret snippet).
    :raises UnknownPredicateError: a predicate or field the signature does not define.
    :raises SignatureError: an index out of range, or a comparison of a vector.

    A syntax tree deeper than :data:`~skillbank.bounds.MAX_NESTING_DEPTH` (counting each
    operator of a chain, since the AST is binary) is refused with a SpecSyntaxError, which
    keeps every recursive consumer of the AST safe.
    """
    formula = _Converter(text).formula(_parse_tree(text), 0)
    if signature is not None:
        signature.check(formula)
    return formula


def parse_expr(text: str) -> Expr:
    """Parse an arithmetic expression over state fields, e.g. ``norm(p_ee - p_r)``."""
    return _Converter(text).expr(_parse_tree(text), 0)


def _parse_tree(text: str) -> Tree[Token]:
    if not isinstance(text, str):
        raise SpecSyntaxError(f"expected text, got {type(text).__name__}", "", 1, 1)
    if not text.strip():
        raise SpecSyntaxError("empty specification", text, 1, 1)
    try:
        tree = _lark().parse(text)
    except UnexpectedInput as exc:
        _raise_syntax(text, exc)
    except LarkError as exc:  # anything else lark may raise: still a positioned error
        raise SpecSyntaxError(f"cannot parse: {exc}", text, 1, 1) from None
    return cast(Tree[Token], tree.children[0])


def _end_position(text: str) -> tuple[int, int]:
    """The position just after the last non-blank character (where more input was expected)."""
    body = text.rstrip()
    line = body.count("\n") + 1
    column = len(body) - (body.rfind("\n") + 1) + 1
    return line, column


def _at(token: Token) -> tuple[int, int]:
    return token.line or 1, token.column or 1


def _previous_token(text: str, token: Token) -> Token | None:
    previous = None
    try:
        for other in _lark().lex(text):
            if _at(other) >= _at(token):
                break
            previous = other
    except LarkError:
        return previous
    return previous


def _raise_syntax(text: str, exc: UnexpectedInput) -> NoReturn:
    if isinstance(exc, UnexpectedCharacters):
        pos = exc.pos_in_stream or 0
        char = text[pos] if 0 <= pos < len(text) else "?"
        raise SpecSyntaxError(f"unexpected character {char!r}", text, exc.line, exc.column)
    if isinstance(exc, UnexpectedToken):
        token = exc.token
        expected = sorted(_TOKEN_NAMES.get(name, name) for name in exc.expected)
        hint = f" (expected {', '.join(expected)})" if expected else ""
        if token.type == "$END":
            line, column = _end_position(text)
            raise SpecSyntaxError(f"unexpected end of input{hint}", text, line, column)
        if token.type in _KEYWORD_TOKENS and "NAME" in exc.expected:
            raise SpecSyntaxError(_keyword_message(str(token)), text, *_at(token))
        before = _previous_token(text, token)
        if before is not None and before.type in _KEYWORD_TOKENS and token.type in _FOLLOWS_NAME:
            raise SpecSyntaxError(_keyword_message(str(before)), text, *_at(before))
        raise SpecSyntaxError(f"unexpected {str(token)!r}{hint}", text, *_at(token))
    line, column = _end_position(text)
    raise SpecSyntaxError("unexpected end of input", text, line, column)


def _keyword_message(word: str) -> str:
    return f"{word!r} is a keyword ({KEYWORDS[word]}) and cannot be used as a name"


class _Converter:
    """Parse tree to AST, deciding formula or expression by position."""

    def __init__(self, text: str) -> None:
        self.text = text

    def fail(self, message: str, node: Tree[Token] | Token) -> NoReturn:
        if isinstance(node, Token):
            line, column = _at(node)
        else:
            line, column = node.meta.line, node.meta.column
        raise SpecSyntaxError(message, self.text, line or 1, column or 1)

    def formula(self, node: Tree[Token] | Token, depth: int) -> Formula:
        if depth > MAX_NESTING_DEPTH:
            self.fail(f"formula nested more than {MAX_NESTING_DEPTH} levels deep", node)
        if isinstance(node, Token):  # not produced by the grammar; defensive
            self.fail(f"unexpected {str(node)!r}", node)
        kind = str(node.data)
        subtrees = [c for c in node.children if isinstance(c, Tree)]
        if kind in _BINARY_FORMULAS:
            left = self.formula(subtrees[0], depth + 1)
            return _BINARY_FORMULAS[kind](left, self.formula(subtrees[1], depth + 1))
        if kind in _UNARY_FORMULAS:
            return _UNARY_FORMULAS[kind](self.formula(subtrees[0], depth + 1))
        if kind == "paren":
            return self.formula(subtrees[0], depth + 1)
        if kind == "name":
            return Atom(str(node.children[0]))
        if kind == "true":
            return TrueF()
        if kind == "false":
            return FalseF()
        if kind == "chain":
            return self.chain(node, depth)
        self.fail("expected a formula, found an arithmetic expression (compare it, e.g. < 1)", node)

    def chain(self, node: Tree[Token], depth: int) -> Formula:
        """``a < b <= c`` is ``(a < b) & (b <= c)``, folded to the left like ``&``."""
        operands = [self.expr(c, depth + 1) for c in node.children if isinstance(c, Tree)]
        ops = [cast(CompareOp, str(c)) for c in node.children if isinstance(c, Token)]
        if depth + len(ops) > MAX_NESTING_DEPTH:
            self.fail(f"formula nested more than {MAX_NESTING_DEPTH} levels deep", node)
        result: Formula = Compare(operands[0], ops[0], operands[1])
        for i in range(1, len(ops)):
            result = And(result, Compare(operands[i], ops[i], operands[i + 1]))
        return result

    def expr(self, node: Tree[Token] | Token, depth: int) -> Expr:
        if depth > MAX_NESTING_DEPTH:
            self.fail(f"expression nested more than {MAX_NESTING_DEPTH} levels deep", node)
        if isinstance(node, Token):
            self.fail(f"unexpected {str(node)!r}", node)
        kind = str(node.data)
        children = node.children
        subtrees = [c for c in children if isinstance(c, Tree)]
        if kind == "number":
            return Num(self.number(children[0]))
        if kind == "name":
            return FieldRef(str(children[0]))
        if kind == "paren":
            return self.expr(subtrees[0], depth + 1)
        if kind == "neg":
            inner = subtrees[0]
            # A literal right after the minus is a negative number, not a negation: `-3`
            # is Num(-3.0), `-(3)` is Neg(Num(3.0)); the printer relies on this.
            if inner.data == "number":
                return Num(-self.number(inner.children[0]))
            return Neg(self.expr(inner, depth + 1))
        if kind == "binop":
            op = cast(ArithOp, str(children[1]))
            return BinOp(op, self.expr(subtrees[0], depth + 1), self.expr(subtrees[1], depth + 1))
        if kind == "index":
            return self.index(node, depth)
        if kind == "call":
            return self.call(node, depth)
        if kind in ("true", "false"):
            self.fail(_keyword_message(kind), node)
        self.fail("expected an arithmetic expression, found a formula", node)

    def number(self, token: Tree[Token] | Token) -> float:
        return float(str(token))

    def index(self, node: Tree[Token], depth: int) -> Expr:
        tokens = [c for c in node.children if isinstance(c, Token)]
        number = next(t for t in tokens if t.type == "NUMBER")
        if not str(number).isdigit():
            self.fail(f"an index must be an integer, not {str(number)!r}", number)
        value = int(str(number))
        if any(t.type == "MINUS" for t in tokens):
            value = -value
        base = next(c for c in node.children if isinstance(c, Tree))
        return Index(self.expr(base, depth + 1), value)

    def call(self, node: Tree[Token], depth: int) -> Expr:
        name_token = cast(Token, node.children[0])
        name = str(name_token)
        if name not in FUNCTIONS:
            matches = close_matches(name, FUNCTIONS)
            hint = f"; did you mean {', '.join(repr(m) for m in matches)}?" if matches else ""
            known = ", ".join(sorted(FUNCTIONS))
            self.fail(f"unknown function {name!r}{hint} (functions: {known})", name_token)
        args = tuple(self.expr(c, depth + 1) for c in node.children if isinstance(c, Tree))
        low, high = FUNCTIONS[name]
        if len(args) < low or 0 <= high < len(args):
            wanted = str(low) if low == high else f"at least {low}" if high < 0 else f"{low}-{high}"
            self.fail(f"{name}() takes {wanted} argument(s), got {len(args)}", name_token)
        return Call(name, args)
