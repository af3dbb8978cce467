"""Boolean, robust and smooth semantics of TLTL on finite trajectories (theory sec. 1).

All three share one evaluator over an *algebra* (join, meet, negation, top, bottom): ``or/and``
on bools for satisfaction, ``max/min`` for robustness, and log-sum-exp for smooth robustness.
Each temporal operator is an O(T) backward recurrence, vectorised over the batch:

    F phi:     r(t) = join(phi(t), r(t+1))                  (a reverse cumulative join)
    G phi:     r(t) = meet(phi(t), r(t+1))
    X phi:     r(t) = phi(t+1),  r(T) = bottom              (strong next)
    phi U psi: r(t) = join(psi(t), meet(phi(t), r(t+1))),   r(T) = psi(T)
    phi T psi: r(t) = join(meet(phi(t), F psi(t+1)), r(t+1)), r(T) = bottom

Arrays are time-major inside, ``(T, *batch)``, so each recurrence step is a contiguous slice.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ShapeError, SpecError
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
    atoms,
)
from skillbank.spec.compile import CompiledAtoms, compile_atoms
from skillbank.spec.parser import parse
from skillbank.spec.signature import StateSignature

Values = NDArray[Any]
#: Trajectory-steps evaluated together; larger batches are split into blocks of trajectories.
BLOCK = 65536
Binary = Callable[[Values, Values], Values]
Unary = Callable[[Values], Values]


@dataclass(frozen=True)
class Algebra:
    """The lattice a semantics is computed in; ``*_suffix`` reduce ``x[t:]`` for every ``t``."""

    join: Binary
    meet: Binary
    neg: Unary
    top: Any
    bottom: Any
    join_suffix: Unary
    meet_suffix: Unary


def _reverse_accumulate(ufunc: np.ufunc) -> Unary:
    return lambda x: ufunc.accumulate(x[::-1], axis=0)[::-1]


BOOLEAN = Algebra(
    np.logical_or,
    np.logical_and,
    np.logical_not,
    True,
    False,
    _reverse_accumulate(np.logical_or),
    _reverse_accumulate(np.logical_and),
)
ROBUST = Algebra(
    np.maximum,
    np.minimum,
    np.negative,
    np.inf,
    -np.inf,
    _reverse_accumulate(np.maximum),
    _reverse_accumulate(np.minimum),
)


def smooth_algebra(beta: float) -> Algebra:
    """``max`` as ``(1/beta) log sum exp(beta a_i)``, ``min`` as the same with ``-beta``.

    ``numpy.logaddexp`` keeps this exact at infinities: ``smax(a, -inf) = a``,
    ``smax(a, +inf) = +inf``, so the constants and a strong ``X`` at the last step stay exact.
    """
    if isinstance(beta, bool) or not isinstance(beta, int | float) or not 0 < beta < np.inf:
        raise SpecError(f"beta must be a positive finite number, got {beta!r}")
    b = float(beta)

    def smax(x: Values, y: Values) -> Values:
        return np.logaddexp(b * x, b * y) / b

    def smin(x: Values, y: Values) -> Values:
        return -np.logaddexp(-b * x, -b * y) / b

    def smax_suffix(x: Values) -> Values:
        return np.logaddexp.accumulate(b * x[::-1], axis=0)[::-1] / b

    def smin_suffix(x: Values) -> Values:
        return -np.logaddexp.accumulate(-b * x[::-1], axis=0)[::-1] / b

    return Algebra(smax, smin, np.negative, np.inf, -np.inf, smax_suffix, smin_suffix)


def _next(values: Values, alg: Algebra) -> Values:
    out = np.empty_like(values)
    out[:-1] = values[1:]
    out[-1] = alg.bottom
    return out


def _until(phi: Values, psi: Values, alg: Algebra) -> Values:
    out = np.empty_like(psi)
    out[-1] = psi[-1]
    for t in range(len(psi) - 2, -1, -1):
        out[t] = alg.join(psi[t], alg.meet(phi[t], out[t + 1]))
    return out


def _then(phi: Values, psi: Values, alg: Algebra) -> Values:
    """``phi T psi = F(phi & X F psi)``."""
    later = _next(alg.join_suffix(psi), alg)
    return alg.join_suffix(alg.meet(phi, later))


#: Each unary operator's value from its operand's, and each binary one's from its two sides'.
_UNARY: dict[type[Formula], Callable[[Values, Algebra], Values]] = {
    Not: lambda phi, alg: alg.neg(phi),
    Next: _next,
    Eventually: lambda phi, alg: alg.join_suffix(phi),
    Always: lambda phi, alg: alg.meet_suffix(phi),
}
_BINARY: dict[type[Formula], Callable[[Values, Values, Algebra], Values]] = {
    And: lambda phi, psi, alg: alg.meet(phi, psi),
    Or: lambda phi, psi, alg: alg.join(phi, psi),
    Implies: lambda phi, psi, alg: alg.join(alg.neg(phi), psi),
    Until: _until,
    Then: _then,
}


def _leaf(
    node: Formula, leaves: dict[AtomicFormula, Values], alg: Algebra, shape: tuple[int, ...]
) -> Values:
    """The value of an atom (given) or of a constant (``top`` or ``bottom`` everywhere)."""
    if isinstance(node, Atom | Compare):
        return leaves[node]
    if isinstance(node, TrueF | FalseF):
        return np.full(shape, alg.top if isinstance(node, TrueF) else alg.bottom)
    raise SpecError(f"not a formula node: {node!r}")


def evaluate(
    formula: Formula, leaves: dict[AtomicFormula, Values], alg: Algebra, shape: tuple[int, ...]
) -> Values:
    """Value of ``formula`` at every position, ``(T, *batch)``, from its atoms' values."""
    memo: dict[Formula, Values] = {}

    def go(node: Formula) -> Values:
        if node in memo:
            return memo[node]
        result: Values
        if isinstance(node, UNARY):
            result = _UNARY[type(node)](go(node.operand), alg)
        elif isinstance(node, BINARY):
            result = _BINARY[type(node)](go(node.left), go(node.right), alg)
        else:
            result = _leaf(node, leaves, alg, shape)
        memo[node] = result
        return result

    return go(formula)


@functools.lru_cache(maxsize=256)
def _compiled(formula: Formula, signature: StateSignature) -> CompiledAtoms:
    return compile_atoms(atoms(formula), signature)


def as_formula(formula: Formula | str, signature: StateSignature) -> Formula:
    """``formula`` itself, or the text parsed and checked against ``signature``."""
    return parse(formula, signature) if isinstance(formula, str) else formula


def prepare(
    formula: Formula, signature: StateSignature, traj: object, boolean: bool
) -> tuple[dict[AtomicFormula, Values], tuple[int, ...]]:
    """Atom values, time-major ``(T, *batch)``, of a trajectory ``(..., T, dim)``."""
    try:
        array = np.asarray(traj, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"a trajectory must be a numeric array: {exc}") from None
    if array.ndim < 2 or array.shape[-1] != signature.dim or array.shape[-2] < 1:
        raise ShapeError(
            f"a trajectory must have shape (T, {signature.dim}) or (batch, T, {signature.dim}) "
            f"with T >= 1, got {array.shape}"
        )
    compiled = _compiled(formula, signature)
    values = compiled.truth(array) if boolean else compiled.robustness(array)
    # A time-major view, (T, *batch, n_atoms), of batch-major memory: numpy's accumulate along
    # time then runs over nearby addresses (about 3x faster than a time-major copy).
    values = np.moveaxis(values, -2, 0)
    leaves = {atom: values[..., i] for i, atom in enumerate(compiled.atoms)}
    return leaves, values.shape[:-1]


def _at_start(
    text: Formula | str, signature: StateSignature, traj: object, alg: Algebra, boolean: bool
) -> Values:
    formula = as_formula(text, signature)
    if isinstance(traj, np.ndarray) and traj.ndim == 3 and traj.shape[0] * traj.shape[1] > BLOCK:
        # Blocks of trajectories bound the memory of the intermediates (one (T, block) array
        # per subformula) whatever the batch size; the values are the same.
        size = max(1, BLOCK // max(1, traj.shape[1]))
        parts = [
            _evaluate_start(formula, signature, traj[i : i + size], alg, boolean)
            for i in range(0, traj.shape[0], size)
        ]
        return np.concatenate(parts)
    return _evaluate_start(formula, signature, traj, alg, boolean)


def _evaluate_start(
    formula: Formula, signature: StateSignature, traj: object, alg: Algebra, boolean: bool
) -> Values:
    leaves, shape = prepare(formula, signature, traj, boolean)
    with np.errstate(invalid="ignore", over="ignore"):
        return np.asarray(evaluate(formula, leaves, alg, shape)[0])


def satisfies(formula: Formula | str, signature: StateSignature, traj: object) -> NDArray[np.bool_]:
    """Whether each trajectory satisfies ``formula`` (finite-trace semantics, X strong).

    :param formula: a formula, or its text (parsed and checked against ``signature``).
    :param traj: ``(T, dim)`` gives shape ``()``; ``(batch, T, dim)`` gives ``(batch,)``.
    :raises ShapeError: a trajectory of another shape (or with no step).
    """
    return _at_start(formula, signature, traj, BOOLEAN, boolean=True).astype(bool)


def robustness(
    formula: Formula | str, signature: StateSignature, traj: object
) -> NDArray[np.float64]:
    """``rho(s_{0:T}, formula)`` by O(T) recurrences: positive only if satisfied.

    ``rho(true) = +inf``, ``rho(f(s) < c) = c - f(s)``, ``rho(F phi, t) = max_{t'>=t} ...``;
    see theory sec. 1 for every operator. Shapes as in :func:`satisfies`.
    """
    return _at_start(formula, signature, traj, ROBUST, boolean=False).astype(np.float64)


def smooth_robustness(
    formula: Formula | str, signature: StateSignature, traj: object, beta: float
) -> NDArray[np.float64]:
    """Robustness with ``max``/``min`` replaced by log-sum-exp at temperature ``beta``.

    ``max_i a_i ~ (1/beta) log sum_i exp(beta a_i)``; the recurrences above are the nesting
    Lemma A.0.1 bounds (``F``/``G`` accumulate into one ``N``-term log-sum-exp each, ``U`` nests
    a binary max and min per step). Converges to :func:`robustness` as ``beta -> inf``.
    """
    alg = smooth_algebra(beta)
    return _at_start(formula, signature, traj, alg, boolean=False).astype(np.float64)
