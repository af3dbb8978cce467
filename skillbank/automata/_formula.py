"""Propositional LTLf formulas in negation normal form, hash-consed, and their progression.

The translation works on formulas whose atoms are integers (the index of an
:data:`~skillbank.spec.ast.AtomicFormula` in sorted printed order). Every node is interned in a
:class:`FormulaTable`, so structurally equal formulas share one integer id and the progression
caches are keyed by ids.

Progression (Bacchus & Kabanza; the LTLf form of De Giacomo & Vardi) rewrites a formula that
must hold at the current position into an obligation on the rest of the trace::

    prog(a, v)       = v(a)                   prog(!a, v) = !v(a)
    prog(X f, v)     = X f                    prog(WX f, v) = WX f      (kept as "terms")
    prog(F f, v)     = prog(f, v) | X F f
    prog(G f, v)     = prog(f, v) & WX G f
    prog(f U g, v)   = prog(g, v) | (prog(f, v) & X (f U g))
    prog(f R g, v)   = prog(g, v) & (prog(f, v) | WX (f R g))

An automaton state is a positive Boolean function of terms ``X f`` / ``WX f``; reading a letter
replaces every term by the progression of its argument. When the trace ends, ``X f`` is false
(strong next) and ``WX f`` is true, which decides acceptance exactly. States are kept as the
antichain of minimal clauses of their DNF, which is canonical for positive Boolean functions,
so the exploration terminates.
"""

from __future__ import annotations

from collections.abc import Iterable

from skillbank.spec import ast

# Node kinds. A node is a tuple (kind, *children ids or atom data).
TRUE, FALSE, LIT, AND, OR, X, WX, F, G, U, R = range(11)

#: A positive DNF over term ids: a set of clauses, each a set of term ids (TRUE = {{}}).
DNF = frozenset[frozenset[int]]
DNF_TRUE: DNF = frozenset({frozenset()})
DNF_FALSE: DNF = frozenset()


def dnf_or(a: DNF, b: DNF) -> DNF:
    """Disjunction of two antichains, with absorption (a clause implied by another goes)."""
    if not a:
        return b
    if not b or a == b:
        return a
    return _absorb(a | b)


def dnf_and(a: DNF, b: DNF) -> DNF:
    """Conjunction of two antichains: pairwise unions of clauses, with absorption."""
    if not a or not b:
        return DNF_FALSE
    if a == DNF_TRUE:
        return b
    if b == DNF_TRUE:
        return a
    return _absorb(frozenset(x | y for x in a for y in b))


def _absorb(clauses: Iterable[frozenset[int]]) -> DNF:
    ordered = sorted(set(clauses), key=len)
    kept: list[frozenset[int]] = []
    for clause in ordered:
        if not any(k <= clause for k in kept):
            kept.append(clause)
    return frozenset(kept)


class FormulaTable:
    """Interns NNF nodes and caches their progression, one table per translation."""

    def __init__(self, n_atoms: int) -> None:
        self.n_atoms = n_atoms
        self._ids: dict[tuple[int, ...], int] = {}
        self.nodes: list[tuple[int, ...]] = []
        self._present: list[int] = []
        self._prog_cache: dict[tuple[int, int], DNF] = {}
        self.true = self._intern((TRUE,))
        self.false = self._intern((FALSE,))

    # -- construction ---------------------------------------------------------------------
    def intern(self, node: tuple[int, ...]) -> int:
        """The id of a node, creating it if new."""
        return self._intern(node)

    def _intern(self, node: tuple[int, ...]) -> int:
        found = self._ids.get(node)
        if found is not None:
            return found
        idx = len(self.nodes)
        self._ids[node] = idx
        self.nodes.append(node)
        self._present.append(self._present_atoms(node))
        return idx

    def _present_atoms(self, node: tuple[int, ...]) -> int:
        kind = node[0]
        if kind == LIT:
            return 1 << node[1]
        if kind in (AND, OR, F, G, U, R):
            mask = 0
            for child in node[1:]:
                mask |= self._present[child]
            return mask
        return 0  # constants and X / WX: nothing is read at the current position

    def present(self, node_id: int) -> int:
        """Bitmask of the atoms that ``prog(node, .)`` reads (those not under X / WX)."""
        return self._present[node_id]

    def lit(self, atom: int, positive: bool) -> int:
        return self._intern((LIT, atom, int(positive)))

    def junction(self, kind: int, children: Iterable[int]) -> int:
        """Flattened, sorted, deduplicated AND / OR with constants absorbed."""
        unit, zero = (self.true, self.false) if kind == AND else (self.false, self.true)
        flat: set[int] = set()
        for child in children:
            if child == zero:
                return zero
            if child == unit:
                continue
            node = self.nodes[child]
            if node[0] == kind:
                flat.update(node[1:])
            else:
                flat.add(child)
        for child in flat:
            node = self.nodes[child]
            if node[0] == LIT and self.lit(node[1], not node[2]) in flat:
                return zero  # a & !a, or a | !a
        if not flat:
            return unit
        if len(flat) == 1:
            return next(iter(flat))
        return self._intern((kind, *sorted(flat)))

    def unary(self, kind: int, child: int) -> int:
        # At an existing position F c == G c == c for a constant c; X false == false and
        # WX true == true. X true ("a next position exists") and WX false stay as they are.
        constant = child in (self.true, self.false)
        if constant and (kind in (F, G) or (kind == X) == (child == self.false)):
            return child
        if kind in (F, G) and self.nodes[child][0] == kind:
            return child  # FF f == F f, GG f == G f
        return self._intern((kind, child))

    def binary(self, kind: int, left: int, right: int) -> int:
        if kind == U:
            if right in (self.true, self.false) or left == self.false:
                return right
            if left == self.true:
                return self.unary(F, right)
        else:  # R
            if right in (self.true, self.false) or left == self.true:
                return right
            if left == self.false:
                return self.unary(G, right)
        return self._intern((kind, left, right))

    # -- progression ----------------------------------------------------------------------
    def prog(self, node_id: int, valuation: int) -> DNF:
        """``prog(node, v)`` as a positive DNF over term ids (see the module docstring)."""
        key = (node_id, valuation & self._present[node_id])
        found = self._prog_cache.get(key)
        if found is None:
            found = self._prog(node_id, key[1])
            self._prog_cache[key] = found
        return found

    def _prog(self, node_id: int, v: int) -> DNF:
        node = self.nodes[node_id]
        kind = node[0]
        if kind == TRUE:
            return DNF_TRUE
        if kind == FALSE:
            return DNF_FALSE
        if kind == LIT:
            return DNF_TRUE if bool((v >> node[1]) & 1) == bool(node[2]) else DNF_FALSE
        if kind in (X, WX):
            return frozenset({frozenset({node_id})})
        if kind == AND:
            return self._prog_all(node[1:], v)
        if kind == OR:
            return self._prog_any(node[1:], v)
        if kind == F:
            return dnf_or(self.prog(node[1], v), self._term(X, node_id))
        if kind == G:
            return dnf_and(self.prog(node[1], v), self._term(WX, node_id))
        if kind == U:
            step = dnf_and(self.prog(node[1], v), self._term(X, node_id))
            return dnf_or(self.prog(node[2], v), step)
        # R
        step = dnf_or(self.prog(node[1], v), self._term(WX, node_id))
        return dnf_and(self.prog(node[2], v), step)

    def _prog_all(self, children: tuple[int, ...], v: int) -> DNF:
        """``prog(a & b & ..., v)``: the conjunction of the children's, stopping once false."""
        acc = DNF_TRUE
        for child in children:
            acc = dnf_and(acc, self.prog(child, v))
            if not acc:
                break
        return acc

    def _prog_any(self, children: tuple[int, ...], v: int) -> DNF:
        """``prog(a | b | ..., v)``: the disjunction of the children's."""
        acc = DNF_FALSE
        for child in children:
            acc = dnf_or(acc, self.prog(child, v))
        return acc

    def _term(self, kind: int, arg: int) -> DNF:
        return frozenset({frozenset({self._intern((kind, arg))})})

    def step_state(self, state: DNF, valuation: int) -> DNF:
        """The successor of an automaton state: each term replaced by its argument's prog."""
        result = DNF_FALSE
        for clause in state:
            acc = DNF_TRUE
            for term in clause:
                acc = dnf_and(acc, self.prog(self.nodes[term][1], valuation))
                if not acc:
                    break
            result = dnf_or(result, acc)
        return result

    def state_present(self, state: DNF) -> int:
        """Atoms that the successor of ``state`` may depend on."""
        mask = 0
        for clause in state:
            for term in clause:
                mask |= self._present[self.nodes[term][1]]
        return mask

    def accepts_empty(self, state: DNF) -> bool:
        """Whether the obligation holds on the empty rest of the trace (X false, WX true)."""
        return any(all(self.nodes[t][0] == WX for t in clause) for clause in state)

    def initial_state(self, root: int) -> DNF:
        """The state before reading s_0: ``X root`` (the empty word is never asked about)."""
        return self._term(X, root)

    # -- from the AST ---------------------------------------------------------------------
    def from_ast(self, formula: ast.Formula, index: dict[str, int], negate: bool = False) -> int:
        """Translate a TLTL AST into an interned NNF node (``T`` as ``F(a & X F b)``)."""
        return _NNF(self, index).visit(formula, negate)


def atom_text(atom: ast.AtomicFormula) -> str:
    """The printed text of an atom (a named predicate prints as its name)."""
    return atom.name if isinstance(atom, ast.Atom) else str(atom)


class _NNF:
    """Pushes negations to the atoms while translating the AST (kept apart for size)."""

    def __init__(self, table: FormulaTable, index: dict[str, int]) -> None:
        self.t = table
        self.index = index

    def visit(self, f: ast.Formula, neg: bool) -> int:
        t = self.t
        if isinstance(f, ast.TrueF | ast.FalseF):
            return t.true if isinstance(f, ast.TrueF) != neg else t.false
        if isinstance(f, ast.Atom | ast.Compare):
            return t.lit(self.index[atom_text(f)], not neg)
        if isinstance(f, ast.Not):
            return self.visit(f.operand, not neg)
        if isinstance(f, ast.And | ast.Or):
            kind = AND if isinstance(f, ast.And) != neg else OR
            return t.junction(kind, (self.visit(f.left, neg), self.visit(f.right, neg)))
        if isinstance(f, ast.Implies):
            kind = OR if not neg else AND
            return t.junction(kind, (self.visit(f.left, not neg), self.visit(f.right, neg)))
        if isinstance(f, ast.Next):
            return t.unary(WX if neg else X, self.visit(f.operand, neg))
        if isinstance(f, ast.Eventually | ast.Always):
            kind = F if isinstance(f, ast.Eventually) != neg else G
            return t.unary(kind, self.visit(f.operand, neg))
        if isinstance(f, ast.Until):
            return t.binary(R if neg else U, self.visit(f.left, neg), self.visit(f.right, neg))
        if isinstance(f, ast.Then):
            inner = ast.And(f.left, ast.Next(ast.Eventually(f.right)))
            return self.visit(ast.Eventually(inner), neg)
        raise TypeError(f"not a TLTL formula node: {f!r}")
