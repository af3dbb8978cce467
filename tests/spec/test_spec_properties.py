"""Properties of the semantics on random formulas and trajectories (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from spec_strategies import SMALL, any_expr, any_formula, small_formula, trajectories

from skillbank.spec import (
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Next,
    Not,
    Or,
    Then,
    Until,
    parse,
    parse_expr,
    robustness,
    robustness_naive,
    satisfies,
    smooth_robustness,
)

FAST = settings(max_examples=150, deadline=None)


@FAST
@given(any_formula())
def test_print_parse_round_trip(formula: Formula) -> None:
    assert parse(str(formula)) == formula


@FAST
@given(any_expr())
def test_expression_round_trip(expr: object) -> None:
    assert parse_expr(str(expr)) == expr


@FAST
@given(small_formula(), trajectories())
def test_soundness(formula: Formula, traj: np.ndarray) -> None:
    """rho > 0 implies the trajectory satisfies the formula, rho < 0 that it violates it."""
    rho = robustness(formula, SMALL, traj)
    sat = satisfies(formula, SMALL, traj)
    assert rho.shape == sat.shape == (traj.shape[0],)
    assert np.all(sat[rho > 0])
    assert not np.any(sat[rho < 0])


@FAST
@given(small_formula(), trajectories())
def test_recurrences_equal_nested_definition(formula: Formula, traj: np.ndarray) -> None:
    # max/min only select values, so the two computations agree exactly.
    np.testing.assert_array_equal(
        robustness(formula, SMALL, traj), robustness_naive(formula, SMALL, traj)
    )


def lemma_bounds(formula: Formula, n: int, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Lemma A.0.1 on the nesting the smooth recurrences compute: ``(below, above)`` per step.

    A smooth max of ``N`` terms overshoots the max by at most ``log(N)/beta`` and never falls
    below it; a smooth min mirrors that. ``F``/``G``/``T`` fold into one ``N``-term
    log-sum-exp per position, ``U`` nests one binary max and one binary min per step.
    """
    two = math.log(2) / beta
    remaining = np.log(np.arange(n, 0, -1)) / beta  # log(N) / beta with N = n - t terms

    def suffix_max(v: np.ndarray) -> np.ndarray:
        return np.maximum.accumulate(v[::-1])[::-1]

    def go(node: Formula) -> tuple[np.ndarray, np.ndarray]:
        zero = np.zeros(n)
        if isinstance(node, Not):
            below, above = go(node.operand)
            return above, below
        if isinstance(node, And | Or | Implies):
            (lb, la), (rb, ra) = go(node.left), go(node.right)
            if isinstance(node, Implies):
                lb, la = la, lb
            if isinstance(node, And):
                return np.maximum(lb, rb) + two, np.maximum(la, ra)
            return np.maximum(lb, rb), np.maximum(la, ra) + two
        if isinstance(node, Next):
            below, above = go(node.operand)
            return np.append(below[1:], 0.0), np.append(above[1:], 0.0)
        if isinstance(node, Eventually):
            below, above = go(node.operand)
            return suffix_max(below), suffix_max(above) + remaining
        if isinstance(node, Always):
            below, above = go(node.operand)
            return suffix_max(below) + remaining, suffix_max(above)
        if isinstance(node, Until):
            (pb, pa), (qb, qa) = go(node.left), go(node.right)
            below, above = qb.copy(), qa.copy()
            for t in range(n - 2, -1, -1):
                inner_b = max(pb[t], below[t + 1]) + two
                inner_a = max(pa[t], above[t + 1])
                below[t], above[t] = max(qb[t], inner_b), max(qa[t], inner_a) + two
            return below, above
        if isinstance(node, Then):
            (pb, pa), (qb, qa) = go(node.left), go(node.right)
            later_b = np.append(suffix_max(qb)[1:], 0.0)
            later_a = np.append((suffix_max(qa) + remaining)[1:], 0.0)
            inner_b, inner_a = np.maximum(pb, later_b) + two, np.maximum(pa, later_a)
            return suffix_max(inner_b), suffix_max(inner_a) + remaining
        return zero, zero  # atoms and constants are exact

    below, above = go(formula)
    return below, above


@FAST
@given(small_formula(), trajectories(), st.sampled_from([0.5, 2.0, 10.0, 100.0]))
def test_smooth_robustness_within_lemma_bounds(
    formula: Formula, traj: np.ndarray, beta: float
) -> None:
    rho = robustness(formula, SMALL, traj)
    smooth = smooth_robustness(formula, SMALL, traj, beta)
    below, above = lemma_bounds(formula, traj.shape[1], beta)
    infinite = np.isinf(rho)
    # Infinities (true, false, X at the end) pass through log-sum-exp exactly.
    np.testing.assert_array_equal(smooth[infinite], rho[infinite])
    finite = ~infinite
    slack = 1e-9 * (1 + np.abs(rho[finite]))
    assert np.all(smooth[finite] >= rho[finite] - below[0] - slack)
    assert np.all(smooth[finite] <= rho[finite] + above[0] + slack)


@FAST
@given(small_formula(), trajectories())
def test_smooth_robustness_converges(formula: Formula, traj: np.ndarray) -> None:
    rho = robustness(formula, SMALL, traj)
    finite = np.isfinite(rho)
    errors = []
    for beta in (1.0, 10.0, 100.0, 1e4, 1e6):
        smooth = smooth_robustness(formula, SMALL, traj, beta)
        below, above = lemma_bounds(formula, traj.shape[1], beta)
        error = np.abs(smooth[finite] - rho[finite])
        assert np.all(error <= max(below[0], above[0]) + 1e-9 * (1 + np.abs(rho[finite])))
        errors.append(float(error.max(initial=0.0)))
    assert errors[-1] < 1e-3


def test_lemma_bounds_are_tight_for_eventually() -> None:
    # F over N equal values: log-sum-exp overshoots by exactly log(N)/beta, the bound itself.
    traj = np.zeros((1, 5, 3))
    formula = parse("F x < 1")
    smooth = smooth_robustness(formula, SMALL, traj, 2.0)
    assert smooth[0] == pytest.approx(1.0 + math.log(5) / 2.0, rel=1e-12)
    assert lemma_bounds(formula, 5, 2.0)[1][0] == pytest.approx(math.log(5) / 2.0)
