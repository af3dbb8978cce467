"""Robustness straight from the nested max/min definitions, O(T^2): the oracle for tests.

Nothing here is clever on purpose: every temporal operator is evaluated at every position ``t``
by its defining formula over the suffix ``t..T`` (theory sec. 1), e.g.

    rho(phi U psi, t) = max_{t' in [t,T]} min(rho(psi, t'), min_{t'' in [t,t')} rho(phi, t''))

so it costs O(T) per position. :func:`skillbank.spec.robustness` must agree with it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import SpecError
from skillbank.spec.ast import (
    BINARY,
    UNARY,
    Always,
    And,
    Atom,
    AtomicFormula,
    Compare,
    Eventually,
    FalseF,
    Formula,
    Implies,
    Next,
    Not,
    Or,
    Then,
    TrueF,
    Until,
)
from skillbank.spec.semantics import Values, as_formula, prepare
from skillbank.spec.signature import StateSignature


def _suffix_operator(phi: Values, reduce_: np.ufunc) -> Values:
    return np.stack([reduce_.reduce(phi[t:], axis=0) for t in range(len(phi))])


def _until_or_then(phi: Values, psi: Values, inner: np.ufunc, empty: float) -> Values:
    """``max_{t'>=t} min(psi(t'), inner_{t<=t''<t'} phi(t''))`` at every ``t``."""
    n = len(psi)
    out = np.empty_like(psi)
    for t in range(n):
        before = np.empty_like(psi[t:])  # before[k] = inner of phi[t .. t+k-1]
        before[0] = empty
        before[1:] = inner.accumulate(phi[t : n - 1], axis=0)
        out[t] = np.max(np.minimum(psi[t:], before), axis=0)
    return out


def _next(phi: Values) -> Values:
    """``rho(X phi, t) = rho(phi, t + 1)``, and ``-inf`` at the last position."""
    out = np.full(phi.shape, -np.inf)
    out[:-1] = phi[1:]
    return out


#: Each unary operator's robustness from its operand's, and each binary one's from its sides'.
_UNARY: dict[type[Formula], Callable[[Values], Values]] = {
    Not: np.negative,
    Next: _next,
    Eventually: lambda phi: _suffix_operator(phi, np.maximum),
    Always: lambda phi: _suffix_operator(phi, np.minimum),
}
_BINARY: dict[type[Formula], Callable[[Values, Values], Values]] = {
    And: np.minimum,
    Or: np.maximum,
    Implies: lambda phi, psi: np.maximum(-phi, psi),
    Until: lambda phi, psi: _until_or_then(phi, psi, np.minimum, np.inf),
    Then: lambda phi, psi: _until_or_then(phi, psi, np.maximum, -np.inf),
}


def naive_values(
    node: Formula, leaves: dict[AtomicFormula, Values], shape: tuple[int, ...]
) -> Values:
    """``rho(node, t)`` for every ``t`` (time-major) from the atoms' values, by definition."""
    if isinstance(node, Atom | Compare):
        return leaves[node]
    if isinstance(node, TrueF):
        return np.full(shape, np.inf)
    if isinstance(node, FalseF):
        return np.full(shape, -np.inf)
    if isinstance(node, UNARY):
        return _UNARY[type(node)](naive_values(node.operand, leaves, shape))
    if isinstance(node, BINARY):
        left = naive_values(node.left, leaves, shape)
        return _BINARY[type(node)](left, naive_values(node.right, leaves, shape))
    raise SpecError(f"not a formula node: {node!r}")


def robustness_naive(
    formula: Formula | str, signature: StateSignature, traj: object
) -> NDArray[np.float64]:
    """Robustness by the nested max/min definition, O(T^2); same shapes as ``robustness``."""
    formula = as_formula(formula, signature)
    leaves, shape = prepare(formula, signature, traj, boolean=False)
    with np.errstate(invalid="ignore", over="ignore"):
        return np.asarray(naive_values(formula, leaves, shape)[0], dtype=np.float64)
