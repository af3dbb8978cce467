"""Atoms evaluated on one state with plain Python floats: a function generated from the AST.

:mod:`skillbank.spec.expr` compiles expressions to numpy closures, which are fast on batches
but pay numpy's per-call cost (a microsecond or more per operation) on a single state; an
environment step evaluates a handful of atoms on one state, and numpy would dominate the step.

:func:`compile_scalar_atoms` writes one Python function for a sequence of atom definitions:
vector widths are static (checked by ``compile_expr`` first), so every vector operation is
unrolled into its components, and each distinct sub-expression is computed once into a local
variable, shared between atoms. The source is generated from the typed AST alone: state
components are read as ``s[<int>]``, every number is read from a tuple of constants, and
operators and functions come from fixed tables; no text of the spec reaches the generated code.
The arithmetic is the same IEEE-754 double arithmetic as numpy's under
``np.errstate(all="ignore")``: division by zero gives a signed infinity or NaN, ``sqrt`` of a
negative number NaN, ``min``/``max`` propagate NaN and keep the second operand on a tie of
``0.0`` and ``-0.0`` as numpy does, and sums start from 0.0 and run in numpy's order.
``tests/spec/test_spec_scalar.py`` checks the agreement on random expressions and on every
predicate of every world.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

from skillbank.errors import SignatureError
from skillbank.spec.ast import (
    And,
    BinOp,
    Call,
    Compare,
    Expr,
    FalseF,
    FieldRef,
    Formula,
    Implies,
    Index,
    Neg,
    Not,
    Num,
    Or,
    TrueF,
)
from skillbank.spec.expr import FieldSlot

State: TypeAlias = Sequence[float]
AtomsFn: TypeAlias = Callable[[State], list[float]]
TruthsFn: TypeAlias = Callable[[State], list[bool]]


def fdiv(a: float, b: float) -> float:
    """``np.divide`` on two floats: a signed infinity or NaN on division by zero."""
    try:
        return a / b
    except ZeroDivisionError:
        if a != a or a == 0.0:
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


_RUNTIME: dict[str, Any] = {"_fdiv": fdiv, "_sqrt": math.sqrt, "_abs": abs, "_nan": math.nan}
_INFIX = {"+": "+", "-": "-", "*": "*"}
_COMPARE = {"<": "<", "<=": "<=", ">": ">", ">=": ">="}

#: A generated value: the name of a local holding a scalar, or the names of a vector's parts.
Value: TypeAlias = "str | tuple[str, ...]"


@dataclass
class _Writer:
    """Emits one assignment per distinct (sub-expression, component) into ``lines``."""

    fields: Mapping[str, FieldSlot]
    lines: list[str] = field(default_factory=list)
    constants: list[float] = field(default_factory=list)
    _memo: dict[tuple[str, str], Value] = field(default_factory=dict)

    def _min(self, a: str, b: str) -> str:
        # np.minimum: NaN if either is NaN; on a tie (0.0 and -0.0) the second operand
        return f"{a} if {a} < {b} or {a} != {a} else {b}"

    def _max(self, a: str, b: str) -> str:
        # np.maximum: NaN if either is NaN; on a tie (0.0 and -0.0) the second operand
        return f"{a} if {a} > {b} or {a} != {a} else {b}"

    def _sqrt(self, a: str) -> str:
        return f"_nan if {a} < 0.0 else _sqrt({a})"  # np.sqrt: NaN below 0

    def _local(self, code: str) -> str:
        name = f"v{len(self.lines)}"
        self.lines.append(f"    {name} = {code}")
        return name

    def constant(self, value: float) -> str:
        self.constants.append(float(value))
        return self._local(f"c[{len(self.constants) - 1}]")

    def expr(self, e: Expr) -> Value:
        key = ("expr", repr(e))  # repr, not equality: it tells 0.0 from -0.0
        if key not in self._memo:
            self._memo[key] = self._expr(e)
        return self._memo[key]

    def _expr(self, e: Expr) -> Value:
        if isinstance(e, Num):
            return self.constant(e.value)
        if isinstance(e, FieldRef):
            start, stop = self.fields[e.name]
            if stop is None:
                return self._local(f"s[{int(start)}]")
            return tuple(self._local(f"s[{int(i)}]") for i in range(start, stop))
        if isinstance(e, Neg):
            return self._map(lambda a: f"-{a}", self.expr(e.operand))
        if isinstance(e, BinOp):
            a, b = self.expr(e.left), self.expr(e.right)
            if e.op == "/":
                return self._zip(lambda x, y: f"_fdiv({x}, {y})", a, b)
            op = _INFIX[e.op]
            return self._zip(lambda x, y: f"{x} {op} {y}", a, b)
        if isinstance(e, Index):
            base = self.expr(e.base)
            assert isinstance(base, tuple)
            return base[e.index]
        if isinstance(e, Call):
            return self._call(e)
        raise SignatureError(f"not an expression: {e!r}")

    def _map(self, template: Callable[[str], str], a: Value) -> Value:
        if isinstance(a, tuple):
            return tuple(self._local(template(x)) for x in a)
        return self._local(template(a))

    def _zip(self, template: Callable[[str, str], str], a: Value, b: Value) -> Value:
        if isinstance(a, tuple) and isinstance(b, tuple):
            return tuple(self._local(template(x, y)) for x, y in zip(a, b, strict=True))
        if isinstance(a, tuple):
            assert isinstance(b, str)
            return tuple(self._local(template(x, b)) for x in a)
        if isinstance(b, tuple):
            return tuple(self._local(template(a, y)) for y in b)
        return self._local(template(a, b))

    def _sum(self, terms: Sequence[str]) -> str:
        # numpy's add.reduce starts from its identity 0.0 (so -0.0 + -0.0 sums to 0.0) and
        # adds the rows of a small vector left to right
        total = self._local(f"0.0 + {terms[0]}")
        for term in terms[1:]:
            total = self._local(f"{total} + {term}")
        return total

    def _call(self, e: Call) -> Value:
        args = [self.expr(a) for a in e.args]
        name = e.func
        if name == "abs":
            return self._map(lambda a: f"_abs({a})", args[0])
        if name == "sqrt":
            return self._map(self._sqrt, args[0])
        if name == "norm":
            v = args[0]
            if not isinstance(v, tuple):
                return self._local(f"_abs({v})")
            return self._local(self._sqrt(self._sum([self._local(f"{x} * {x}") for x in v])))
        if name == "dot":
            a, b = args
            if isinstance(a, tuple) and isinstance(b, tuple):
                return self._sum([self._local(f"{x} * {y}") for x, y in zip(a, b, strict=True)])
            return self._local(f"{a} * {b}")
        if name in ("min", "max"):
            pairwise = self._min if name == "min" else self._max
            if len(args) == 1:
                v = args[0]
                if not isinstance(v, tuple):
                    return v
                result = v[0]
                for x in v[1:]:
                    result = self._local(pairwise(result, x))
                return result
            value = args[0]
            for other in args[1:]:
                value = self._zip(pairwise, value, other)
            return value
        raise SignatureError(f"unknown function {name!r}")

    def scalar(self, e: Expr) -> str:
        v = self.expr(e)
        if isinstance(v, tuple):
            raise SignatureError(f"{e} is a vector where a scalar is needed")
        return v

    def formula(self, f: Formula, truth: bool) -> str:
        """A local holding the robustness (``truth=False``) or the truth of a formula."""
        key = ("truth" if truth else "robustness", repr(f))
        if key not in self._memo:
            self._memo[key] = self._truth(f) if truth else self._robustness(f)
        found = self._memo[key]
        assert isinstance(found, str)
        return found

    def _robustness(self, f: Formula) -> str:
        if isinstance(f, Compare):
            a, b = self.scalar(f.left), self.scalar(f.right)
            return self._local(f"{b} - {a}" if f.op in ("<", "<=") else f"{a} - {b}")
        if isinstance(f, TrueF | FalseF):
            return self.constant(math.inf if isinstance(f, TrueF) else -math.inf)
        if isinstance(f, Not):
            return self._local(f"-{self.formula(f.operand, False)}")
        if isinstance(f, And | Or | Implies):
            left, right = self.formula(f.left, False), self.formula(f.right, False)
            if isinstance(f, And):
                return self._local(self._min(left, right))
            if isinstance(f, Or):
                return self._local(self._max(left, right))
            return self._local(self._max(self._local(f"-{left}"), right))
        raise SignatureError(f"a predicate definition must be propositional, not {f}")

    def _truth(self, f: Formula) -> str:
        if isinstance(f, Compare):
            a, b = self.scalar(f.left), self.scalar(f.right)
            return self._local(f"{a} {_COMPARE[f.op]} {b}")
        if isinstance(f, TrueF | FalseF):
            return self._local(str(isinstance(f, TrueF)))
        if isinstance(f, Not):
            return self._local(f"not {self.formula(f.operand, True)}")
        if isinstance(f, And | Or | Implies):
            left, right = self.formula(f.left, True), self.formula(f.right, True)
            if isinstance(f, And):
                return self._local(f"{left} and {right}")
            if isinstance(f, Or):
                return self._local(f"{left} or {right}")
            return self._local(f"(not {left}) or {right}")
        raise SignatureError(f"a predicate definition must be propositional, not {f}")


def _function(
    definitions: Sequence[Formula], fields: Mapping[str, FieldSlot], truth: bool
) -> Callable[[State], list[Any]]:
    writer = _Writer(fields)
    outputs = [writer.formula(d, truth) for d in definitions]
    name = "truth" if truth else "robustness"
    source = "\n".join(
        [f"def {name}(s, c=c):", *writer.lines, f"    return [{', '.join(outputs)}]"]
    )
    namespace: dict[str, Any] = {**_RUNTIME, "c": tuple(writer.constants)}
    exec(compile(source, f"<skillbank atoms: {name}>", "exec"), namespace)
    fn: Callable[[State], list[Any]] = namespace[name]
    fn.__doc__ = source
    return fn


def compile_scalar_atoms(
    definitions: Sequence[Formula], fields: Mapping[str, FieldSlot]
) -> tuple[AtomsFn, TruthsFn]:
    """Two functions of one state (a sequence of floats; a list is fastest): the robustness
    of every definition and its exact truth, in order. The definitions must be propositional
    formulas over well-shaped comparisons (``compile_expr`` has checked them)."""
    return _function(definitions, fields, False), _function(definitions, fields, True)
