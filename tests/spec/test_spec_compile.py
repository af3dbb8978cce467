"""Compiled atoms: values of expressions, exact truth at boundaries, shapes and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skillbank.errors import ShapeError, SignatureError, SpecSyntaxError, UnknownPredicateError
from skillbank.spec import Atom, Compare, StateSignature, compile_atoms, parse

SIG = StateSignature.build(
    7,
    {"x": 0, "y": 1, "u": (1, 4), "v": (4, 7)},
    {"inside": "0 < x < 2 & !(y >= 1)", "either": ("x > 1 | y > 3 -> x < 0", False)},
)
STATE = np.array([1.5, 2.0, -3.0, 4.0, 1.0, 2.0, 2.0])  # u = (2, -3, 4), v = (1, 2, 2)


def rho(text: str, states: np.ndarray = STATE) -> float:
    formula = parse(text, SIG)
    assert isinstance(formula, Compare | Atom)
    return float(compile_atoms([formula], SIG).robustness(states)[..., 0])


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x < 3", 3 - 1.5),
        ("x > 3", 1.5 - 3),
        ("x <= 1.5", 0.0),
        ("x >= y", 1.5 - 2.0),
        ("norm(v) < 4", 4 - 3.0),
        ("norm(u - v) < 1", 1 - math.sqrt(1 + 25 + 4)),
        ("dot(u, v) > 0", 2 - 6 + 8),
        ("abs(u[1]) < 4", 4 - 3.0),
        ("sqrt(v[2]) < 2", 2 - math.sqrt(2)),
        ("min(u) < 0", 0 - (-3.0)),
        ("max(u) < 0", 0 - 4.0),
        ("max(x, y, -1) < 0", -2.0),
        ("min(u, v)[2] > 0", 2.0),
        ("max(u, 0)[1] < 1", 1.0),
        ("(u * 2 - v)[0] > 0", 3.0),
        ("(x - u)[2] < 0", 2.5),
        ("u[-1] > 3", 1.0),
        ("-x / 2 > -1", -0.75 + 1),
        ("2 * -x + y < 0", 1.0),
        ("norm(x) < 2", 0.5),
    ],
)
def test_comparison_robustness(text: str, expected: float) -> None:
    assert rho(text) == pytest.approx(expected, abs=1e-12)


def test_named_predicates_use_their_definitions() -> None:
    # inside = min(x - 0, 2 - x, -(y - 1)) = min(1.5, 0.5, -1)
    assert rho("inside") == pytest.approx(-1.0)
    # either = (x > 1 | y > 3) -> x < 0 = max(-max(x - 1, y - 3), 0 - x) = max(-0.5, -1.5)
    assert rho("either") == pytest.approx(-0.5)
    compiled = compile_atoms([Atom("inside"), Atom("either")], SIG)
    inside_state = STATE.copy()
    inside_state[:2] = [1.0, 0.0]  # 0 < 1 < 2 and not y >= 1: inside holds, with rho 1
    # either: the antecedent x > 1 fails exactly at its boundary, so the implication holds
    # with robustness max(-max(0, -3), -1) = 0.
    assert compiled.truth(inside_state).tolist() == [True, True]
    assert compiled.robustness(inside_state).tolist() == [1.0, 0.0]


def test_truth_is_exact_at_the_boundary() -> None:
    atoms = [parse("x <= 1.5"), parse("x < 1.5"), parse("x >= 1.5"), parse("x > 1.5")]
    compiled = compile_atoms(atoms, SIG)  # type: ignore[arg-type]
    assert compiled.truth(STATE).tolist() == [True, False, True, False]
    assert compiled.robustness(STATE).tolist() == [0.0, 0.0, 0.0, 0.0]


def test_batches_keep_leading_axes() -> None:
    atoms = [parse("x < 1"), Atom("inside"), parse("norm(v) > 1")]
    compiled = compile_atoms(atoms, SIG)  # type: ignore[arg-type]
    states = np.random.default_rng(0).normal(size=(4, 5, 7))
    r, t = compiled.robustness(states), compiled.truth(states)
    assert r.shape == t.shape == (4, 5, 3)
    assert r.dtype == np.float64 and t.dtype == np.bool_
    np.testing.assert_allclose(r[..., 0], 1 - states[..., 0])
    np.testing.assert_allclose(r[..., 2], np.linalg.norm(states[..., 4:7], axis=-1) - 1)
    assert np.all(t[r > 0]) and not np.any(t[r < 0])
    assert compiled.index(Atom("inside")) == 1


def test_no_atoms() -> None:
    compiled = compile_atoms([], SIG)
    assert compiled.robustness(np.zeros((2, 7))).shape == (2, 0)


@pytest.mark.parametrize("bad", [np.zeros((3, 6)), np.zeros(8), [["a"] * 7]])
def test_wrong_state_shapes(bad: object) -> None:
    compiled = compile_atoms([parse("x < 1")], SIG)  # type: ignore[list-item]
    with pytest.raises(ShapeError):
        compiled.robustness(bad)
    with pytest.raises(ShapeError):
        compiled.truth(bad)


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        ("u < 1", SignatureError, "vector of length 3"),
        ("u - v < 1", SignatureError, "vector of length 3"),
        ("dot(u, x) < 1", SignatureError, "same length"),
        ("min(u, (1, 2)) < 1", None, None),
        ("u[3] < 1", SignatureError, "index 3 is out of range"),
        ("u[-4] < 1", SignatureError, "index -4 is out of range"),
        ("x[0] < 1", SignatureError, "cannot be indexed"),
        ("norm(u)[0] < 1", SignatureError, "cannot be indexed"),
        ("w < 1", UnknownPredicateError, "unknown field 'w'"),
    ],
)
def test_shape_errors_are_signature_errors(
    text: str, error: type[Exception] | None, message: str | None
) -> None:
    if error is None:  # not even syntax: there are no tuple literals
        with pytest.raises(SpecSyntaxError):
            parse(text)
        return
    with pytest.raises(error, match=message):
        compile_atoms([parse(text)], SIG)  # type: ignore[list-item]


def test_vector_arithmetic_mixing_scalars_compiles() -> None:
    compiled = compile_atoms([parse("norm(u - x) > v[0]")], SIG)  # type: ignore[list-item]
    expected = math.sqrt(0.5**2 + 4.5**2 + 2.5**2) - 1.0
    assert compiled.robustness(STATE)[0] == pytest.approx(expected)


def test_unknown_predicate_has_close_matches() -> None:
    with pytest.raises(UnknownPredicateError) as info:
        compile_atoms([Atom("insid")], SIG)
    assert info.value.close_matches == ["inside"]
