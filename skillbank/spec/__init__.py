"""skillbank.spec: the TLTL specification language.

* :func:`parse` / :func:`parse_expr`: text to a frozen AST (``str(node)`` prints it back).
* :class:`StateSignature`: the named fields of a state vector and the predicates over them.
* :func:`compile_atoms`: atomic propositions to vectorised robustness and truth over states.
* :func:`satisfies`, :func:`robustness`, :func:`smooth_robustness`: Boolean, robust and smooth
  semantics of a formula on trajectories ``(T, dim)`` or ``(batch, T, dim)`` (theory sec. 1).
"""

from skillbank.spec.ast import (
    Always,
    And,
    Atom,
    AtomicFormula,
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
    atoms,
)
from skillbank.spec.compile import CompiledAtoms, compile_atoms
from skillbank.spec.parser import parse, parse_expr
from skillbank.spec.reference import robustness_naive
from skillbank.spec.semantics import robustness, satisfies, smooth_robustness
from skillbank.spec.signature import FieldSpec, PredicateSpec, StateSignature

__all__ = [
    "Always",
    "And",
    "Atom",
    "AtomicFormula",
    "BinOp",
    "Call",
    "Compare",
    "CompiledAtoms",
    "Eventually",
    "Expr",
    "FalseF",
    "FieldRef",
    "FieldSpec",
    "Formula",
    "Implies",
    "Index",
    "Neg",
    "Next",
    "Not",
    "Num",
    "Or",
    "PredicateSpec",
    "StateSignature",
    "Then",
    "TrueF",
    "Until",
    "atoms",
    "compile_atoms",
    "parse",
    "parse_expr",
    "robustness",
    "robustness_naive",
    "satisfies",
    "smooth_robustness",
]
