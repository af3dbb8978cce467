"""Frozen AST of TLTL formulas and of the arithmetic expressions inside predicates.

Nodes are immutable, hashable and compare structurally, so they can key dictionaries (the
automaton translation hash-conses formulas through them). ``str(node)`` prints text that
:func:`skillbank.spec.parse` reads back to an equal node.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

# ---------------------------------------------------------------------------------------------
# Arithmetic expressions (inside comparisons)
# ---------------------------------------------------------------------------------------------

ArithOp = Literal["+", "-", "*", "/"]
CompareOp = Literal["<", "<=", ">", ">="]
FUNCTIONS: dict[str, tuple[int, int]] = {
    # name: (min arity, max arity); a negative max means "any number >= min"
    "norm": (1, 1),
    "abs": (1, 1),
    "sqrt": (1, 1),
    "dot": (2, 2),
    "min": (1, -1),
    "max": (1, -1),
}


@dataclass(frozen=True, slots=True)
class Expr:
    """Base class of arithmetic expressions over the fields of a state."""

    def __str__(self) -> str:
        from skillbank.spec.printer import format_expr  # noqa: PLC0415 (a cycle: that module imports this one)

        return format_expr(self)


@dataclass(frozen=True, slots=True)
class Num(Expr):
    """A numeric literal."""

    value: float


@dataclass(frozen=True, slots=True)
class FieldRef(Expr):
    """A named field of the state signature (a scalar or a vector)."""

    name: str


@dataclass(frozen=True, slots=True)
class Index(Expr):
    """``base[index]``: one component of a vector field."""

    base: Expr
    index: int


@dataclass(frozen=True, slots=True)
class Neg(Expr):
    """``-operand``: arithmetic negation."""

    operand: Expr


@dataclass(frozen=True, slots=True)
class BinOp(Expr):
    """``left op right`` for one of ``+ - * /``."""

    op: ArithOp
    left: Expr
    right: Expr


@dataclass(frozen=True, slots=True)
class Call(Expr):
    """``func(args...)``: one of :data:`FUNCTIONS`, within its arity."""

    func: str
    args: tuple[Expr, ...]


# ---------------------------------------------------------------------------------------------
# Formulas
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Formula:
    """Base class of TLTL formulas."""

    def __str__(self) -> str:
        from skillbank.spec.printer import format_formula  # noqa: PLC0415 (a cycle: that module imports this one)

        return format_formula(self)


@dataclass(frozen=True, slots=True)
class TrueF(Formula):
    """``true``: holds at every position."""


@dataclass(frozen=True, slots=True)
class FalseF(Formula):
    """``false``: holds nowhere."""


@dataclass(frozen=True, slots=True)
class Atom(Formula):
    """A named predicate of the state signature (``psi_r``)."""

    name: str


@dataclass(frozen=True, slots=True)
class Compare(Formula):
    """An inline comparison ``left op right``; a chain ``1 < x < 3`` parses to an ``And``."""

    left: Expr
    op: CompareOp
    right: Expr


@dataclass(frozen=True, slots=True)
class Not(Formula):
    """``!phi``: negation (robustness flips sign)."""

    operand: Formula


@dataclass(frozen=True, slots=True)
class And(Formula):
    """``phi & psi``: conjunction (robustness is the min)."""

    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Or(Formula):
    """``phi | psi``: disjunction (robustness is the max)."""

    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Implies(Formula):
    """``phi -> psi == !phi | psi``."""

    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Next(Formula):
    """``X phi``, strong: false at the last position."""

    operand: Formula


@dataclass(frozen=True, slots=True)
class Eventually(Formula):
    """``F phi``: phi at some position from now on (max over the suffix)."""

    operand: Formula


@dataclass(frozen=True, slots=True)
class Always(Formula):
    """``G phi``: phi at every position from now on (min over the suffix)."""

    operand: Formula


@dataclass(frozen=True, slots=True)
class Until(Formula):
    """``phi U psi``: psi at some position, phi at every position before it."""

    left: Formula
    right: Formula


@dataclass(frozen=True, slots=True)
class Then(Formula):
    """``phi T psi == F(phi & X F psi)``: phi at some position, psi strictly later."""

    left: Formula
    right: Formula


#: The atomic propositions of the automaton layer: named predicates and inline comparisons.
AtomicFormula = Atom | Compare
UNARY = (Not, Next, Eventually, Always)
BINARY = (And, Or, Implies, Until, Then)


def atoms(formula: Formula) -> tuple[AtomicFormula, ...]:
    """The distinct atomic propositions of ``formula``, sorted by their printed text."""
    found: dict[str, AtomicFormula] = {}
    stack: list[Formula] = [formula]
    while stack:
        node = stack.pop()
        if isinstance(node, Atom | Compare):
            found.setdefault(str(node), node)
        elif isinstance(node, UNARY):
            stack.append(node.operand)
        elif isinstance(node, BINARY):
            stack.append(node.left)
            stack.append(node.right)
    return tuple(found[key] for key in sorted(found))
