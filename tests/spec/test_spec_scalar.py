"""The single-state atom functions give exactly what the batched numpy closures give.

Exactly means bit for bit: NaN where NaN, the same infinities, the same sign of zero (which a
later division turns into the sign of an infinity), on random expressions with every
operator and function (division by zero, square roots of
negative numbers and overflow included) and on every predicate of every world.
"""

from __future__ import annotations

import ast
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from spec_strategies import SMALL

from skillbank.sim import world_signature
from skillbank.spec import Atom, BinOp, Call, Compare, Expr, FieldRef, Index, Neg, Num
from skillbank.spec.compile import compile_atoms
from skillbank.spec.scalar import fdiv

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, 2.0, 1e-300, 1e300, -1e300, math.inf, -math.inf, math.nan]
WORLDS = ["skillbank/GridWorld-v0", "skillbank/Plates-v0", "skillbank/PlatesEE-v0"]


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal as IEEE doubles: NaN where NaN, the same values and the same sign of zero."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    nan = np.isnan(a)
    return bool(
        a.shape == b.shape
        and np.array_equal(nan, np.isnan(b))
        and np.array_equal(a[~nan], b[~nan])
        and np.array_equal(np.signbit(a[~nan]), np.signbit(b[~nan]))
    )


def numbers() -> st.SearchStrategy[float]:
    return st.one_of(st.sampled_from(SPECIAL), st.floats(-10, 10, allow_nan=False))


def scalar_and_vector() -> tuple[st.SearchStrategy[Expr], st.SearchStrategy[Expr]]:
    """Well-shaped scalar and vector (length 2) expressions over SMALL, every operator."""
    ops = st.sampled_from(["+", "-", "*", "/"])
    scalar_leaf = st.one_of(numbers().map(Num), st.sampled_from([FieldRef("x"), FieldRef("y")]))
    vector_leaf: st.SearchStrategy[Expr] = st.just(FieldRef("p"))

    def grow_vector(v: st.SearchStrategy[Expr]) -> st.SearchStrategy[Expr]:
        return st.one_of(
            v.map(Neg),
            st.builds(BinOp, ops, v, v),
            st.builds(BinOp, ops, v, scalar_leaf),
            st.builds(BinOp, ops, scalar_leaf, v),
            st.sampled_from(["abs", "sqrt"]).flatmap(lambda f: v.map(lambda e: Call(f, (e,)))),
            st.builds(lambda a, b: Call("min", (a, b)), v, v),
            st.builds(lambda a, s: Call("max", (a, s)), v, scalar_leaf),
        )

    vector = st.recursive(vector_leaf, grow_vector, max_leaves=4)

    def grow_scalar(s: st.SearchStrategy[Expr]) -> st.SearchStrategy[Expr]:
        return st.one_of(
            s.map(Neg),
            st.builds(BinOp, ops, s, s),
            st.sampled_from(["abs", "sqrt", "norm"]).flatmap(
                lambda f: s.map(lambda e: Call(f, (e,)))
            ),
            vector.map(lambda v: Call("norm", (v,))),
            st.builds(lambda a, b: Call("dot", (a, b)), vector, vector),
            st.builds(lambda a, b: Call("dot", (a, b)), s, s),
            st.sampled_from(["min", "max"]).flatmap(lambda f: vector.map(lambda v: Call(f, (v,)))),
            st.lists(s, min_size=2, max_size=3).map(lambda a: Call("max", tuple(a))),
            st.builds(Index, vector, st.sampled_from([0, 1, -1, -2])),
        )

    return st.recursive(scalar_leaf, grow_scalar, max_leaves=6), vector


SCALAR, _ = scalar_and_vector()
STATES = st.lists(st.tuples(numbers(), numbers(), numbers()), min_size=1, max_size=8)


def check(atoms: list, states: np.ndarray) -> None:
    compiled = compile_atoms(atoms, SMALL)
    batch_rho, batch_truth = compiled.robustness(states), compiled.truth(states)
    for row, rho, truth in zip(states.tolist(), batch_rho, batch_truth, strict=True):
        assert same_bits(np.array(compiled.robustness_one(row)), rho), (atoms, row)
        assert compiled.truth_one(row) == truth.tolist(), (atoms, row)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.builds(Compare, SCALAR, st.sampled_from(["<", "<=", ">", ">="]), SCALAR),
        min_size=1,
        max_size=4,
    ),
    STATES,
)
def test_comparisons_agree_bit_for_bit(atoms: list, rows: list) -> None:
    check(atoms, np.array(rows, dtype=np.float64))


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.one_of(
            st.sampled_from([Atom("a"), Atom("b"), Atom("c")]),
            st.builds(Compare, SCALAR, st.sampled_from(["<", ">="]), SCALAR),
        ),
        min_size=1,
        max_size=5,
    ),
    STATES,
)
def test_named_predicates_agree(atoms: list, rows: list) -> None:
    check(atoms, np.array(rows, dtype=np.float64))


def test_division_by_zero_is_numpys() -> None:
    with np.errstate(all="ignore"):
        for a in SPECIAL:
            for b in [0.0, -0.0, *SPECIAL]:
                expected = np.divide(np.float64(a), np.float64(b))
                assert same_bits(np.array(fdiv(a, b)), np.array(expected)), (a, b)


@pytest.mark.parametrize("world_id", WORLDS)
def test_every_world_predicate_agrees_on_random_and_boundary_states(world_id: str) -> None:
    sig = world_signature(world_id)
    compiled = compile_atoms([Atom(name) for name in sig.predicate_names], sig)
    rng = np.random.default_rng(0)
    states = rng.normal(scale=0.5, size=(400, sig.dim))
    states[:50] = np.round(states[:50] * 4) / 4  # on a quarter grid: ties and exact zeros
    states[50:60] = 0.0
    states[60:70] = rng.choice(SPECIAL, size=(10, sig.dim))
    batch_rho, batch_truth = compiled.robustness(states), compiled.truth(states)
    for row, rho, truth in zip(states.tolist(), batch_rho, batch_truth, strict=True):
        assert same_bits(np.array(compiled.robustness_one(row)), rho), row
        assert compiled.truth_one(row) == truth.tolist(), row


def test_generated_code_reads_only_the_state_and_constants() -> None:
    """The generated source is arithmetic on ``s[i]``, ``c[i]`` and a few fixed functions."""
    sig = world_signature("skillbank/PlatesEE-v0")
    compiled = compile_atoms([Atom(name) for name in sig.predicate_names], sig)
    for fn in (compiled.robustness_one, compiled.truth_one):
        tree = ast.parse(fn.__doc__ or "")
        (definition,) = tree.body
        assert isinstance(definition, ast.FunctionDef)
        for node in ast.walk(definition):
            assert not isinstance(node, ast.Attribute | ast.Import | ast.ImportFrom | ast.Lambda)
            if isinstance(node, ast.Name):
                assert re.fullmatch(r"v\d+|s|c|_sqrt|_nan|_abs|_fdiv", node.id), node.id
            if isinstance(node, ast.Subscript):
                assert isinstance(node.value, ast.Name) and node.value.id in {"s", "c"}
                assert isinstance(node.slice, ast.Constant) and type(node.slice.value) is int
            if isinstance(node, ast.Call):
                assert isinstance(node.func, ast.Name), ast.dump(node)
                assert node.func.id in {"_sqrt", "_abs", "_fdiv"}, node.func.id
            if isinstance(node, ast.Constant) and not isinstance(node.value, bool):
                assert node.value in (0.0, None) or type(node.value) is int, node.value
