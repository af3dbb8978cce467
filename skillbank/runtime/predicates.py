"""Truth of predicate atoms from their JSON trees (written by ``skillbank.compose.package``).

A tree is a JSON object with an ``op``: ``true``/``false``; ``not`` (``arg``); ``and``/``or``
(``args``); ``cmp`` (``cmp`` one of ``< <= > >=``, ``left``, ``right``); and the expressions
``num`` (``value``), ``field`` (``start``, ``stop`` or ``null`` for a scalar), ``index``
(``base``, ``index``), ``neg`` (``arg``), ``+ - * /`` (``left``, ``right``) and ``call``
(``func``, ``args``). The semantics are those of ``skillbank.spec``: vectors broadcast with
scalars over the last axis, ``norm`` of a scalar is its absolute value, ``min``/``max`` of one
vector reduce it and of several arguments are elementwise.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError

Array = NDArray[np.float64]
_CMP: dict[str, Callable[[Array, Array], NDArray[np.bool_]]] = {
    "<": np.less,
    "<=": np.less_equal,
    ">": np.greater,
    ">=": np.greater_equal,
}
_ARITH: dict[str, Callable[[Array, Array], Array]] = {
    "+": np.add,
    "-": np.subtract,
    "*": np.multiply,
    "/": np.divide,
}


def _node(tree: Any, key: str) -> Any:
    if not isinstance(tree, dict) or key not in tree:
        raise ArtifactError(f"malformed predicate tree: missing {key!r} in {tree!r:.80}")
    return tree[key]


def evaluate_expr(tree: Any, states: Array) -> tuple[Array, bool]:
    """Value of an expression over ``states (n, dim)``, and whether it is a vector."""
    op = _node(tree, "op")
    if op == "num":
        return np.full(states.shape[:-1], float(_node(tree, "value"))), False
    if op == "field":
        start, stop = int(_node(tree, "start")), tree.get("stop")
        if stop is None:
            return states[..., start], False
        return states[..., start : int(stop)], True
    if op == "index":
        base, _ = evaluate_expr(_node(tree, "base"), states)
        return base[..., int(_node(tree, "index"))], False
    if op == "neg":
        value, vec = evaluate_expr(_node(tree, "arg"), states)
        return -value, vec
    if op in _ARITH:
        left, lv = evaluate_expr(_node(tree, "left"), states)
        right, rv = evaluate_expr(_node(tree, "right"), states)
        left = left[..., None] if rv and not lv else left
        right = right[..., None] if lv and not rv else right
        with np.errstate(divide="ignore", invalid="ignore"):
            return _ARITH[op](left, right), lv or rv
    if op == "call":
        return _call(str(_node(tree, "func")), _node(tree, "args"), states)
    raise ArtifactError(f"malformed predicate tree: unknown expression op {op!r}")


def _call(func: str, arg_trees: Any, states: Array) -> tuple[Array, bool]:
    args = [evaluate_expr(t, states) for t in arg_trees]
    if func in ("abs", "sqrt"):
        value, vec = args[0]
        return (np.abs(value) if func == "abs" else np.sqrt(value)), vec
    if func == "norm":
        value, vec = args[0]
        return (np.sqrt(np.sum(np.square(value), axis=-1)) if vec else np.abs(value)), False
    if func == "dot":
        (a, av), (b, _) = args
        return (np.sum(a * b, axis=-1) if av else a * b), False
    if func in ("min", "max"):
        if len(args) == 1:
            value, vec = args[0]
            if not vec:
                return value, False
            return (np.min(value, axis=-1) if func == "min" else np.max(value, axis=-1)), False
        vec = any(v for _, v in args)
        values = [a[..., None] if vec and not v else a for a, v in args]
        pairwise = np.minimum if func == "min" else np.maximum
        result = values[0]
        for value in values[1:]:
            result = pairwise(result, value)
        return result, vec
    raise ArtifactError(f"malformed predicate tree: unknown function {func!r}")


def evaluate_truth(tree: Any, states: Array) -> NDArray[np.bool_]:
    """Boolean value of a propositional tree over ``states (n, dim)``, shape ``(n,)``."""
    op = _node(tree, "op")
    n = states.shape[:-1]
    if op == "true":
        return np.ones(n, dtype=bool)
    if op == "false":
        return np.zeros(n, dtype=bool)
    if op == "not":
        return ~evaluate_truth(_node(tree, "arg"), states)
    if op in ("and", "or"):
        parts = [evaluate_truth(t, states) for t in _node(tree, "args")]
        out = parts[0]
        for part in parts[1:]:
            out = (out & part) if op == "and" else (out | part)
        return out
    if op == "cmp":
        cmp = _CMP.get(str(_node(tree, "cmp")))
        if cmp is None:
            raise ArtifactError(f"malformed predicate tree: unknown comparison {tree['cmp']!r}")
        left, _ = evaluate_expr(_node(tree, "left"), states)
        right, _ = evaluate_expr(_node(tree, "right"), states)
        return np.asarray(cmp(left, right), dtype=bool)
    raise ArtifactError(f"malformed predicate tree: unknown formula op {op!r}")


def evaluate_robustness(tree: Any, states: Array) -> Array:
    """Robustness of a propositional tree over ``states (n, dim)``, shape ``(n,)``.

    The semantics of ``skillbank.spec``: ``b - a`` for ``a < b`` (and ``<=``), ``a - b`` for
    ``a > b`` (and ``>=``); ``not`` negates, ``and`` is the min, ``or`` the max; ``true`` and
    ``false`` are ``+inf`` and ``-inf``.
    """
    op = _node(tree, "op")
    n = states.shape[:-1]
    if op in ("true", "false"):
        return np.full(n, np.inf if op == "true" else -np.inf)
    if op == "not":
        return -evaluate_robustness(_node(tree, "arg"), states)
    if op in ("and", "or"):
        parts = [evaluate_robustness(t, states) for t in _node(tree, "args")]
        pick = np.minimum if op == "and" else np.maximum
        out = parts[0]
        for part in parts[1:]:
            out = pick(out, part)
        return out
    if op == "cmp":
        cmp = str(_node(tree, "cmp"))
        if cmp not in _CMP:
            raise ArtifactError(f"malformed predicate tree: unknown comparison {cmp!r}")
        left, _ = evaluate_expr(_node(tree, "left"), states)
        right, _ = evaluate_expr(_node(tree, "right"), states)
        return np.asarray(right - left if cmp in ("<", "<=") else left - right, dtype=np.float64)
    raise ArtifactError(f"malformed predicate tree: unknown formula op {op!r}")
