"""Predicate expressions compiled to vectorised numpy closures (built from the AST, never eval).

Closures work on *field-major* states ``(dim, *batch)``: a compiled expression maps them to
``(*batch)`` (a scalar value) or ``(k, *batch)`` (a vector of length ``k``). With the vector axis
first, a field is a block of contiguous rows, a scalar broadcasts against a vector by numpy's
ordinary rules, and ``norm`` adds rows; :class:`skillbank.spec.CompiledAtoms` transposes
blocks of states into this layout. Shapes are known when compiling, so every misuse (a
vector compared with a number, an index out of range, vectors of different lengths) is a
:class:`SignatureError` before any data is seen.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import SignatureError, UnknownPredicateError
from skillbank.spec.ast import BinOp, Call, Compare, Expr, FieldRef, Index, Neg, Num

Array = NDArray[np.float64]
ArrayFn = Callable[[Array], Array]
BoolFn = Callable[[Array], NDArray[np.bool_]]

#: A field's place in the state vector: ``(index, None)`` for a scalar, ``(start, stop)`` for a
#: vector slice ``[start, stop)``.
FieldSlot = tuple[int, int | None]

_ARITH: dict[str, Callable[[Array, Array], Array]] = {
    "+": np.add,
    "-": np.subtract,
    "*": np.multiply,
    "/": np.divide,
}


@dataclass(frozen=True, slots=True)
class CompiledExpr:
    """A closure over numpy plus its static width (``None`` for a scalar)."""

    fn: ArrayFn
    width: int | None


def _field(name: str, fields: Mapping[str, FieldSlot]) -> CompiledExpr:
    if name not in fields:
        raise UnknownPredicateError(name, fields, kind="field")
    start, stop = fields[name]
    if stop is None:
        return CompiledExpr(lambda s: s[start], None)
    return CompiledExpr(lambda s: s[start:stop], stop - start)


def _broadcast_width(a: int | None, b: int | None, where: Expr) -> int | None:
    if a is not None and b is not None and a != b:
        raise SignatureError(f"in {where}: vectors of lengths {a} and {b} do not match")
    return a if a is not None else b


def _index(expr: Index, fields: Mapping[str, FieldSlot]) -> CompiledExpr:
    base = compile_expr(expr.base, fields)
    if base.width is None:
        raise SignatureError(f"in {expr}: {expr.base} is a scalar and cannot be indexed")
    i = expr.index
    if not -base.width <= i < base.width:
        raise SignatureError(
            f"in {expr}: index {i} is out of range for {expr.base} of length {base.width}"
        )
    fn = base.fn
    return CompiledExpr(lambda s: fn(s)[i], None)


def _call(expr: Call, fields: Mapping[str, FieldSlot]) -> CompiledExpr:
    args = [compile_expr(a, fields) for a in expr.args]
    fns = [a.fn for a in args]
    name = expr.func
    if name in ("abs", "sqrt"):
        unary = np.abs if name == "abs" else np.sqrt
        f0 = fns[0]
        return CompiledExpr(lambda s: unary(f0(s)), args[0].width)
    if name == "norm":
        f0, width = fns[0], args[0].width
        if width is None:  # the norm of a scalar is its absolute value
            return CompiledExpr(lambda s: np.abs(f0(s)), None)
        return CompiledExpr(lambda s: np.sqrt(np.add.reduce(np.square(f0(s)), axis=0)), None)
    if name == "dot":
        if args[0].width != args[1].width:
            raise SignatureError(
                f"in {expr}: dot() needs two vectors of the same length "
                f"(got {_describe(args[0].width)} and {_describe(args[1].width)})"
            )
        fa, fb = fns
        if args[0].width is None:
            return CompiledExpr(lambda s: fa(s) * fb(s), None)
        return CompiledExpr(lambda s: np.add.reduce(fa(s) * fb(s), axis=0), None)
    if name in ("min", "max"):
        return _extremum(expr, args)
    raise SignatureError(f"unknown function {name!r}")


def _extremum(expr: Call, args: list[CompiledExpr]) -> CompiledExpr:
    """``min(v)`` reduces a vector; ``min(a, b, ...)`` is elementwise over its arguments."""
    reduce_ = np.min if expr.func == "min" else np.max
    pairwise = np.minimum if expr.func == "min" else np.maximum
    fns = [a.fn for a in args]
    if len(args) == 1:
        f0 = fns[0]
        if args[0].width is None:
            return args[0]
        return CompiledExpr(lambda s: reduce_(f0(s), axis=0), None)
    width: int | None = None
    for a in args:
        width = _broadcast_width(width, a.width, expr)

    def elementwise(s: Array) -> Array:
        result = fns[0](s)
        for f in fns[1:]:
            result = pairwise(result, f(s))
        return result

    return CompiledExpr(elementwise, width)


def _describe(width: int | None) -> str:
    return "a scalar" if width is None else f"a vector of length {width}"


def compile_expr(expr: Expr, fields: Mapping[str, FieldSlot]) -> CompiledExpr:
    """Compile an expression over the named ``fields`` of a state vector."""
    if isinstance(expr, Num):
        value = float(expr.value)
        return CompiledExpr(lambda s: np.full(s.shape[1:], value), None)
    if isinstance(expr, FieldRef):
        return _field(expr.name, fields)
    if isinstance(expr, Neg):
        inner = compile_expr(expr.operand, fields)
        f0 = inner.fn
        return CompiledExpr(lambda s: np.negative(f0(s)), inner.width)
    if isinstance(expr, BinOp):
        left, right = compile_expr(expr.left, fields), compile_expr(expr.right, fields)
        width = _broadcast_width(left.width, right.width, expr)
        op, fl, fr = _ARITH[expr.op], left.fn, right.fn
        return CompiledExpr(lambda s: op(fl(s), fr(s)), width)
    if isinstance(expr, Index):
        return _index(expr, fields)
    if isinstance(expr, Call):
        return _call(expr, fields)
    raise SignatureError(f"not an expression: {expr!r}")


@dataclass(frozen=True, slots=True)
class CompiledCompare:
    """Robustness and exact truth of one comparison ``left op right``.

    ``a < b`` and ``a <= b`` have robustness ``b - a``; ``a > b`` and ``a >= b`` have ``a - b``
    (docs/theory.md: ``rho(f(s) < c) = c - f(s)``). Truth uses the exact operator, so ``x <= 3`` is
    true at 3 where its robustness is 0.
    """

    robustness: ArrayFn
    truth: BoolFn


_TRUTH: dict[str, Callable[[Array, Array], NDArray[np.bool_]]] = {
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
}


def compile_compare(compare: Compare, fields: Mapping[str, FieldSlot]) -> CompiledCompare:
    """Compile a comparison; both sides must be scalars (a SignatureError otherwise)."""
    left, right = compile_expr(compare.left, fields), compile_expr(compare.right, fields)
    for side in (left, right):
        if side.width is not None:
            raise SignatureError(
                f"in {compare}: a comparison needs a scalar on each side, but one side is "
                f"{_describe(side.width)}; use norm(...), an index such as v[0], or min/max"
            )
    fl, fr, truth = left.fn, right.fn, _TRUTH[compare.op]
    if compare.op in ("<", "<="):
        return CompiledCompare(lambda s: fr(s) - fl(s), lambda s: truth(fl(s), fr(s)))
    return CompiledCompare(lambda s: fl(s) - fr(s), lambda s: truth(fl(s), fr(s)))
