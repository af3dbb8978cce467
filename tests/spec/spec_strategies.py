"""Hypothesis strategies: random formulas, expressions and trajectories over a small signature."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from skillbank.spec import (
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
    StateSignature,
    Then,
    TrueF,
    Until,
)
from skillbank.spec.ast import FUNCTIONS

#: x and y are scalars, p is the vector (y, z); a, b, c are named predicates.
SMALL = StateSignature.build(
    3,
    {"x": 0, "y": 1, "p": (1, 3)},
    {"a": "x > 0", "b": "y <= 0.5", "c": ("norm(p) < 1 | x >= 1", False)},
)

NAMES = st.sampled_from(["x", "y", "p", "p_ee", "psi_r", "_q1", "norm_"])
COMPARE_OPS = st.sampled_from(["<", "<=", ">", ">="])
ARITH_OPS = st.sampled_from(["+", "-", "*", "/"])


def _finite_numbers() -> st.SearchStrategy[float]:
    return st.one_of(
        st.integers(-1000, 1000).map(float),
        st.floats(allow_nan=False, allow_infinity=False, width=64),
        st.sampled_from([0.05, -0.05, 1e-5, 2.5e300, -0.0]),
    )


def any_expr() -> st.SearchStrategy[Expr]:
    """Syntactically valid expressions, not necessarily well shaped (for the round trip)."""
    leaves: st.SearchStrategy[Expr] = st.one_of(_finite_numbers().map(Num), NAMES.map(FieldRef))

    def extend(children: st.SearchStrategy[Expr]) -> st.SearchStrategy[Expr]:
        def call(name: str) -> st.SearchStrategy[Expr]:
            low, high = FUNCTIONS[name]
            size = st.integers(low, high if high >= 0 else low + 2)
            return size.flatmap(
                lambda n: st.tuples(*[children] * n).map(lambda args: Call(name, args))
            )

        return st.one_of(
            children.map(Neg),
            st.builds(BinOp, ARITH_OPS, children, children),
            st.builds(Index, children, st.integers(-3, 5)),
            st.sampled_from(sorted(FUNCTIONS)).flatmap(call),
        )

    return st.recursive(leaves, extend, max_leaves=6)


def any_formula() -> st.SearchStrategy[Formula]:
    """Formulas with every operator, atoms and comparisons over :func:`any_expr`."""
    leaves: st.SearchStrategy[Formula] = st.one_of(
        st.just(TrueF()),
        st.just(FalseF()),
        NAMES.map(Atom),
        st.builds(Compare, any_expr(), COMPARE_OPS, any_expr()),
    )
    return st.recursive(leaves, _formula_ops, max_leaves=8)


def _formula_ops(children: st.SearchStrategy[Formula]) -> st.SearchStrategy[Formula]:
    unary = st.sampled_from([Not, Next, Eventually, Always])
    binary = st.sampled_from([And, Or, Implies, Until, Then])
    return st.one_of(
        st.builds(lambda op, f: op(f), unary, children),
        st.builds(lambda op, f, g: op(f, g), binary, children, children),
    )


def scalar_expr() -> st.SearchStrategy[Expr]:
    """Well-shaped scalar expressions over :data:`SMALL` (no division by a variable)."""
    leaves: st.SearchStrategy[Expr] = st.one_of(
        st.sampled_from([-1.0, -0.5, 0.0, 0.5, 1.0, 2.0]).map(Num),
        st.sampled_from([FieldRef("x"), FieldRef("y"), Index(FieldRef("p"), 1)]),
        st.just(Call("norm", (FieldRef("p"),))),
        st.just(Call("dot", (FieldRef("p"), FieldRef("p")))),
        st.just(Call("max", (FieldRef("p"),))),
    )

    def extend(children: st.SearchStrategy[Expr]) -> st.SearchStrategy[Expr]:
        return st.one_of(
            children.map(Neg),
            st.builds(BinOp, st.sampled_from(["+", "-", "*"]), children, children),
            st.builds(BinOp, st.just("/"), children, st.sampled_from([Num(2.0), Num(-4.0)])),
            children.map(lambda e: Call("abs", (e,))),
            st.lists(children, min_size=2, max_size=3).map(lambda a: Call("min", tuple(a))),
        )

    return st.recursive(leaves, extend, max_leaves=4)


def small_formula(max_leaves: int = 7) -> st.SearchStrategy[Formula]:
    """Formulas that evaluate over :data:`SMALL`: every operator, every kind of atom."""
    leaves: st.SearchStrategy[Formula] = st.one_of(
        st.sampled_from([Atom("a"), Atom("b"), Atom("c"), TrueF(), FalseF()]),
        st.builds(Compare, scalar_expr(), COMPARE_OPS, scalar_expr()),
    )
    return st.recursive(leaves, _formula_ops, max_leaves=max_leaves)


@st.composite
def trajectories(draw: st.DrawFn, max_t: int = 6, max_batch: int = 3) -> np.ndarray:
    """``(batch, T, 3)`` trajectories on a half-integer grid, so comparisons often tie."""
    batch = draw(st.integers(1, max_batch))
    steps = draw(st.integers(1, max_t))
    cells = draw(
        st.lists(st.integers(-4, 4), min_size=batch * steps * 3, max_size=batch * steps * 3)
    )
    jitter = draw(st.sampled_from([0.0, 0.1, math.pi / 10]))
    values = np.asarray(cells, dtype=np.float64).reshape(batch, steps, 3) / 2 + jitter
    return values
