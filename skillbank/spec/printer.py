"""AST to text with the fewest parentheses such that ``parse(format_formula(f)) == f``.

Each node has a binding level (higher binds tighter), mirroring ``grammar.lark``; a child is
parenthesised only where the parser would otherwise group it differently. Two details keep the
round trip exact: a chain ``a < b < c`` prints as one (the parser folds it back to the same
``And``), and ``Neg(Num(3.0))`` prints as ``-(3)`` because ``-3`` parses as ``Num(-3.0)``.
"""

from __future__ import annotations

import math

from skillbank.spec.ast import (
    Always,
    And,
    Atom,
    BinOp,
    Call,
    Compare,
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

# Formula levels (loosest first); right-associative operators are marked in _RIGHT_ASSOC.
_IMPLIES, _OR, _AND, _TEMPORAL, _UNARY, _COMPARE, _PRIMARY = range(1, 8)
_BINARY_FORMULA: dict[type[Formula], tuple[str, int]] = {
    Implies: ("->", _IMPLIES),
    Or: ("|", _OR),
    And: ("&", _AND),
    Until: ("U", _TEMPORAL),
    Then: ("T", _TEMPORAL),
}
_RIGHT_ASSOC = (Implies, Until, Then)
_UNARY_FORMULA: dict[type[Formula], str] = {Not: "!", Next: "X ", Eventually: "F ", Always: "G "}

# Expression levels.
_SUM, _PRODUCT, _NEG, _POSTFIX, _ATOM = range(1, 6)
_EXPR_LEVEL = {"+": _SUM, "-": _SUM, "*": _PRODUCT, "/": _PRODUCT}


def format_number(value: float) -> str:
    """Shortest text that parses back to ``value`` (integers without a fraction)."""
    if math.isinf(value):
        # 1e999 overflows to infinity when read back, which keeps the round trip exact.
        return "1e999" if value > 0 else "-1e999"
    if math.isnan(value):
        return "nan"
    if float(value).is_integer() and abs(value) < 1e16:
        return str(int(value)) if value != 0 or math.copysign(1.0, value) > 0 else "-0"
    return repr(float(value))


def _expr_level(expr: Expr) -> int:
    if isinstance(expr, BinOp):
        return _EXPR_LEVEL[expr.op]
    if isinstance(expr, Neg):
        return _NEG
    if isinstance(expr, Num):
        return _NEG if format_number(expr.value).startswith("-") else _ATOM
    if isinstance(expr, Index):
        return _POSTFIX
    return _ATOM


def _wrap(text: str, parens: bool) -> str:
    return f"({text})" if parens else text


def format_expr(expr: Expr) -> str:
    """Print an arithmetic expression; ``parse_expr(format_expr(e)) == e``."""
    if isinstance(expr, Num):
        return format_number(expr.value)
    if isinstance(expr, FieldRef):
        return expr.name
    if isinstance(expr, Neg):
        inner = expr.operand
        parens = _expr_level(inner) < _NEG or isinstance(inner, Num)
        return "-" + _wrap(format_expr(inner), parens)
    if isinstance(expr, BinOp):
        level = _EXPR_LEVEL[expr.op]
        left = _wrap(format_expr(expr.left), _expr_level(expr.left) < level)
        right = _wrap(format_expr(expr.right), _expr_level(expr.right) <= level)
        return f"{left} {expr.op} {right}"
    if isinstance(expr, Index):
        base = _wrap(format_expr(expr.base), _expr_level(expr.base) < _POSTFIX)
        return f"{base}[{expr.index}]"
    if isinstance(expr, Call):
        return f"{expr.func}({', '.join(format_expr(a) for a in expr.args)})"
    raise TypeError(f"not an expression node: {expr!r}")


def _chain(formula: Formula) -> tuple[list[Expr], list[str]] | None:
    """The operands and operators of ``formula`` if it prints as one comparison chain."""
    if isinstance(formula, Compare):
        return [formula.left, formula.right], [formula.op]
    if isinstance(formula, And) and isinstance(formula.right, Compare):
        head = _chain(formula.left)
        if head is not None and head[0][-1] == formula.right.left:
            return [*head[0], formula.right.right], [*head[1], formula.right.op]
    return None


def _formula_level(formula: Formula) -> int:
    kind = type(formula)
    if kind in _BINARY_FORMULA:
        if kind is And and _chain(formula) is not None:
            return _COMPARE
        return _BINARY_FORMULA[kind][1]
    if kind in _UNARY_FORMULA:
        return _UNARY
    if kind is Compare:
        return _COMPARE
    return _PRIMARY


def format_formula(formula: Formula) -> str:
    """Print a formula with minimal parentheses; ``parse(format_formula(f)) == f``.

    Levels, loosest first: ``->`` (right), ``|``, ``&`` (left), ``U``/``T`` (right), unary
    ``! X F G``, comparisons; a chain ``1 < x < 3`` is printed as one.
    """
    chain = _chain(formula)
    if chain is not None:
        operands, ops = chain
        parts = [format_expr(operands[0])]
        for op, operand in zip(ops, operands[1:], strict=True):
            parts += [op, format_expr(operand)]
        return " ".join(parts)
    kind = type(formula)
    if isinstance(formula, And | Or | Implies | Until | Then):
        symbol, level = _BINARY_FORMULA[kind]
        right_assoc = isinstance(formula, _RIGHT_ASSOC)
        left_level, right_level = _formula_level(formula.left), _formula_level(formula.right)
        left_parens = left_level <= level if right_assoc else left_level < level
        right_parens = right_level < level if right_assoc else right_level <= level
        left = _wrap(format_formula(formula.left), left_parens)
        right = _wrap(format_formula(formula.right), right_parens)
        return f"{left} {symbol} {right}"
    if isinstance(formula, Not | Next | Eventually | Always):
        parens = _formula_level(formula.operand) < _UNARY
        prefix = _UNARY_FORMULA[kind]
        # `F(a & b)` reads better than `F (a & b)`; the space only separates a keyword from a name.
        return (prefix.strip() if parens else prefix) + _wrap(
            format_formula(formula.operand), parens
        )
    if isinstance(formula, Atom):
        return formula.name
    if isinstance(formula, TrueF):
        return "true"
    if isinstance(formula, FalseF):
        return "false"
    raise TypeError(f"not a formula node: {formula!r}")
