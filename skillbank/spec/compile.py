"""Atomic propositions compiled against a signature into batched robustness and truth.

``compile_atoms(atoms, signature)`` gives a :class:`CompiledAtoms` whose ``robustness(states)``
maps states ``(..., dim)`` to ``(..., n_atoms)`` float64 and ``truth(states)`` to the same shape
of bools. Named predicates are evaluated through their propositional definitions with
``rho(!p) = -rho(p)``, ``rho(p & q) = min``, ``rho(p | q) = max``,
``rho(p -> q) = max(-rho(p), rho(q))``; truth uses the exact comparisons, so
``truth => rho >= 0`` and ``rho > 0 => truth`` hold atom by atom.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ShapeError, SignatureError
from skillbank.spec.ast import (
    And,
    Atom,
    AtomicFormula,
    Compare,
    FalseF,
    Formula,
    Implies,
    Not,
    Or,
    TrueF,
)
from skillbank.spec.expr import Array, ArrayFn, BoolFn, FieldSlot, compile_compare
from skillbank.spec.scalar import AtomsFn, TruthsFn, compile_scalar_atoms
from skillbank.spec.signature import StateSignature

_BLOCK = 8192


def _const(value: float) -> tuple[ArrayFn, BoolFn]:
    truth = value > 0
    return (lambda s: np.full(s.shape[1:], value), lambda s: np.full(s.shape[1:], truth))


def _compile_propositional(
    formula: Formula, slots: Mapping[str, FieldSlot]
) -> tuple[ArrayFn, BoolFn]:
    """Robustness and truth closures of a propositional formula over comparisons."""
    if isinstance(formula, Compare):
        compiled = compile_compare(formula, slots)
        return compiled.robustness, compiled.truth
    if isinstance(formula, TrueF):
        return _const(np.inf)
    if isinstance(formula, FalseF):
        return _const(-np.inf)
    if isinstance(formula, Not):
        r, t = _compile_propositional(formula.operand, slots)
        return (lambda s: np.negative(r(s)), lambda s: np.logical_not(t(s)))
    if isinstance(formula, And | Or | Implies):
        rl, tl = _compile_propositional(formula.left, slots)
        rr, tr = _compile_propositional(formula.right, slots)
        if isinstance(formula, And):
            return (lambda s: np.minimum(rl(s), rr(s)), lambda s: np.logical_and(tl(s), tr(s)))
        if isinstance(formula, Or):
            return (lambda s: np.maximum(rl(s), rr(s)), lambda s: np.logical_or(tl(s), tr(s)))
        return (
            lambda s: np.maximum(np.negative(rl(s)), rr(s)),
            lambda s: np.logical_or(np.logical_not(tl(s)), tr(s)),
        )
    raise SignatureError(f"a predicate definition must be propositional, not {formula}")


@dataclass(frozen=True)
class CompiledAtoms:
    """Vectorised robustness and truth of a fixed sequence of atomic propositions."""

    atoms: tuple[AtomicFormula, ...]
    signature: StateSignature
    _robustness: tuple[ArrayFn, ...] = field(repr=False, compare=False)
    _truth: tuple[BoolFn, ...] = field(repr=False, compare=False)
    #: ``rho(s, atom_i)`` of one state given as floats (a list is fastest), on plain floats:
    #: the same values as :meth:`robustness` without numpy's per-call cost.
    robustness_one: AtomsFn = field(repr=False, compare=False)
    #: The exact Boolean value of every atom on one state given as floats.
    truth_one: TruthsFn = field(repr=False, compare=False)

    @property
    def n_atoms(self) -> int:
        """Number of compiled atoms (the size of the last output axis)."""
        return len(self.atoms)

    def index(self, atom: AtomicFormula) -> int:
        """Position of ``atom`` on the last output axis."""
        try:
            return self.atoms.index(atom)
        except ValueError:
            raise SignatureError(f"{atom} is not among the compiled atoms") from None

    def _states(self, states: object) -> Array:
        try:
            array = np.asarray(states, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ShapeError(f"states must be a numeric array: {exc}") from None
        if array.ndim < 1 or array.shape[-1] != self.signature.dim:
            raise ShapeError(
                f"states must have shape (..., {self.signature.dim}), got {array.shape}"
            )
        return array

    def robustness(self, states: object) -> Array:
        """``rho(s, atom_i)`` for every state: ``(..., dim) -> (..., n_atoms)`` float64."""
        return self._evaluate(self._robustness, self._states(states), np.float64)

    def truth(self, states: object) -> NDArray[np.bool_]:
        """Exact Boolean value of every atom: ``(..., dim) -> (..., n_atoms)`` bool."""
        return self._evaluate(self._truth, self._states(states), np.bool_)

    def _evaluate(
        self, fns: Sequence[ArrayFn] | Sequence[BoolFn], array: Array, dtype: type[Any]
    ) -> NDArray[Any]:
        flat = array.reshape(-1, array.shape[-1])
        out = np.empty((flat.shape[0], len(fns)), dtype=dtype)
        # Blocks of states, transposed to field-major (see expr.py), keep each expression's
        # temporaries small, dense and in cache: several times faster than one big batch.
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for start in range(0, flat.shape[0], _BLOCK):
                block = np.ascontiguousarray(flat[start : start + _BLOCK].T)  # field-major
                for j, fn in enumerate(fns):
                    out[start : start + _BLOCK, j] = fn(block)
        return out.reshape(*array.shape[:-1], len(fns))


def compile_atoms(atoms: Sequence[AtomicFormula], signature: StateSignature) -> CompiledAtoms:
    """Compile ``atoms`` (named predicates or inline comparisons) against ``signature``.

    Robustness of a comparison is ``b - a`` for ``a < b`` and ``a <= b`` and ``a - b`` for
    ``a > b`` and ``a >= b`` (theory sec. 1: ``rho(f(s) < c) = c - f(s)``).

    :raises UnknownPredicateError: a predicate or field the signature lacks.
    :raises SignatureError: an index out of range or a comparison of vectors.
    """
    robustness: list[ArrayFn] = []
    truth: list[BoolFn] = []
    definitions: list[Formula] = []
    for atom in atoms:
        if isinstance(atom, Atom):
            definition = signature.predicate(atom.name).definition
        elif isinstance(atom, Compare):
            definition = atom
        else:
            raise SignatureError(f"not an atomic formula (a predicate or a comparison): {atom}")
        r, t = _compile_propositional(definition, signature.field_slots)  # checks the shapes
        robustness.append(r)
        truth.append(t)
        definitions.append(definition)
    robustness_one, truth_one = compile_scalar_atoms(definitions, signature.field_slots)
    return CompiledAtoms(
        tuple(atoms), signature, tuple(robustness), tuple(truth), robustness_one, truth_one
    )
