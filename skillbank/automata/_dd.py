"""Symbolic progression: decision diagrams over the current letter's atoms, DNF leaves.

``prog(f, v)`` depends on the valuation ``v`` of the atoms read now; computing it for every
valuation costs ``2**k`` per state. Instead, :class:`ProgressionDD` builds ``prog(f, .)`` once per
formula node as a reduced, hash-consed decision diagram (atoms tested in index order; leaves the
positive DNFs of :mod:`skillbank.automata._formula`), combined by memoised ``apply``. A state's
successor function is then a diagram whose paths are the cubes of its outgoing guards, and
``ite(x, L, L) = L`` merges valuations with equal successors (``x | (a & x) == x`` included,
since leaves are canonical antichains).
"""

from __future__ import annotations

from skillbank.automata._formula import (
    AND,
    DNF,
    DNF_FALSE,
    DNF_TRUE,
    FALSE,
    LIT,
    OR,
    TRUE,
    WX,
    F,
    FormulaTable,
    G,
    U,
    X,
    dnf_and,
    dnf_or,
)

_LEAF = 1 << 30  # the "variable" of a leaf: after every atom


class ProgressionDD:
    """Decision diagrams of ``prog`` for the nodes of one :class:`FormulaTable`."""

    def __init__(self, table: FormulaTable) -> None:
        self.table = table
        self.var: list[int] = []
        self.lo: list[int] = []
        self.hi: list[int] = []
        self.leaf_dnf: dict[int, DNF] = {}
        self._leaf_ids: dict[DNF, int] = {}
        self._node_ids: dict[tuple[int, int, int], int] = {}
        self._apply_cache: dict[tuple[int, int, int], int] = {}
        self._prog_cache: dict[int, int] = {}
        self.false = self.leaf(DNF_FALSE)
        self.true = self.leaf(DNF_TRUE)

    def leaf(self, dnf: DNF) -> int:
        found = self._leaf_ids.get(dnf)
        if found is None:
            found = self._leaf_ids[dnf] = self._new(_LEAF, -1, -1)
            self.leaf_dnf[found] = dnf
        return found

    def node(self, var: int, lo: int, hi: int) -> int:
        if lo == hi:
            return lo
        key = (var, lo, hi)
        found = self._node_ids.get(key)
        if found is None:
            found = self._node_ids[key] = self._new(var, lo, hi)
        return found

    def _new(self, var: int, lo: int, hi: int) -> int:
        self.var.append(var)
        self.lo.append(lo)
        self.hi.append(hi)
        return len(self.var) - 1

    def apply(self, op: int, a: int, b: int) -> int:
        """``a op b`` (op AND / OR) on diagrams, leaves combined as DNFs."""
        absorbing, unit = (self.false, self.true) if op == AND else (self.true, self.false)
        if a == absorbing or b == absorbing:
            return absorbing
        if a in (unit, b):
            return b
        if b == unit:
            return a
        if a > b:
            a, b = b, a
        key = (op, a, b)
        found = self._apply_cache.get(key)
        if found is not None:
            return found
        va, vb = self.var[a], self.var[b]
        if va == vb == _LEAF:
            la, lb = self.leaf_dnf[a], self.leaf_dnf[b]
            result = self.leaf(dnf_and(la, lb) if op == AND else dnf_or(la, lb))
        else:
            v = min(va, vb)
            a0, a1 = (self.lo[a], self.hi[a]) if va == v else (a, a)
            b0, b1 = (self.lo[b], self.hi[b]) if vb == v else (b, b)
            result = self.node(v, self.apply(op, a0, b0), self.apply(op, a1, b1))
        self._apply_cache[key] = result
        return result

    def term(self, kind: int, arg: int) -> int:
        return self.leaf(frozenset({frozenset({self.table.intern((kind, arg))})}))

    def prog(self, node_id: int) -> int:
        """The diagram of ``v -> prog(node, v)``."""
        found = self._prog_cache.get(node_id)
        if found is None:
            found = self._prog_cache[node_id] = self._prog(node_id)
        return found

    def _prog(self, node_id: int) -> int:
        node = self.table.nodes[node_id]
        kind = node[0]
        if kind in (TRUE, FALSE):
            return self.true if kind == TRUE else self.false
        if kind == LIT:
            pos = bool(node[2])
            return self.node(
                node[1], self.false if pos else self.true, self.true if pos else self.false
            )
        if kind in (X, WX):
            return self.leaf(frozenset({frozenset({node_id})}))
        if kind in (AND, OR):
            acc = self.true if kind == AND else self.false
            for child in node[1:]:
                acc = self.apply(kind, acc, self.prog(child))
            return acc
        if kind == F:
            return self.apply(OR, self.prog(node[1]), self.term(X, node_id))
        if kind == G:
            return self.apply(AND, self.prog(node[1]), self.term(WX, node_id))
        if kind == U:
            step = self.apply(AND, self.prog(node[1]), self.term(X, node_id))
            return self.apply(OR, self.prog(node[2]), step)
        step = self.apply(OR, self.prog(node[1]), self.term(WX, node_id))  # R
        return self.apply(AND, self.prog(node[2]), step)

    def successors(self, state: DNF) -> int:
        """The diagram of ``v -> successor of state under v``."""
        result = self.false
        for clause in state:
            acc = self.true
            for term in clause:
                acc = self.apply(AND, acc, self.prog(self.table.nodes[term][1]))
            result = self.apply(OR, result, acc)
        return result

    def paths(self, root: int) -> list[tuple[DNF, list[tuple[int, bool]]]]:
        """Every (leaf DNF, cube of literals) path of a diagram."""
        out: list[tuple[DNF, list[tuple[int, bool]]]] = []
        stack: list[tuple[int, list[tuple[int, bool]]]] = [(root, [])]
        while stack:
            at, lits = stack.pop()
            var = self.var[at]
            if var == _LEAF:
                out.append((self.leaf_dnf[at], lits))
                continue
            stack.append((self.lo[at], [*lits, (var, False)]))
            stack.append((self.hi[at], [*lits, (var, True)]))
        return out
