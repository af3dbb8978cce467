"""Reference material for the automata tests: random formulas and Spot's LTLf -> DFA.

Spot is an LTL/omega-automata library written elsewhere; skillbank's translation is checked
against it. ``spot.from_ltlf`` encodes a finite trace with an ``alive`` proposition, and
``spot.to_finite`` turns the Buchi automaton back into an automaton on finite words. Both read
the first letter from the initial state, like skillbank (which reads ``s_0`` first).
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Sequence

import spot

from skillbank.automata.translate import DFACore
from skillbank.spec import ast

ATOMS = ("a", "b", "c", "d")


def spot_text(f: ast.Formula) -> str:
    """The formula in Spot's LTLf syntax (``T`` written as ``F(a & X[!] F b)``).

    Spot's LTLf ``X`` is the weak next; TLTL's ``X`` is strong, Spot's ``X[!]``.
    """
    if isinstance(f, ast.TrueF):
        return "1"
    if isinstance(f, ast.FalseF):
        return "0"
    if isinstance(f, ast.Atom):
        return f.name
    if isinstance(f, ast.Not):
        return f"!({spot_text(f.operand)})"
    unary = {ast.Next: "X[!]", ast.Eventually: "F", ast.Always: "G"}
    for cls, op in unary.items():
        if isinstance(f, cls):
            return f"{op}({spot_text(f.operand)})"  # type: ignore[attr-defined]
    if isinstance(f, ast.Then):
        return f"F(({spot_text(f.left)}) & X[!] F({spot_text(f.right)}))"
    binary = {ast.And: "&", ast.Or: "|", ast.Implies: "->", ast.Until: "U"}
    for cls, op in binary.items():
        if isinstance(f, cls):
            return f"(({spot_text(f.left)}) {op} ({spot_text(f.right)}))"  # type: ignore[attr-defined]
    raise TypeError(f)


def random_formula(rng: random.Random, depth: int, atoms: Sequence[str] = ATOMS) -> ast.Formula:
    """A random formula using every operator of TLTL."""
    if depth == 0 or rng.random() < 0.2:
        roll = rng.random()
        if roll < 0.05:
            return ast.TrueF()
        if roll < 0.1:
            return ast.FalseF()
        return ast.Atom(rng.choice(list(atoms)))
    op = rng.choice(["!", "&", "|", "->", "X", "F", "G", "U", "T"])
    if op in ("!", "X", "F", "G"):
        cls = {"!": ast.Not, "X": ast.Next, "F": ast.Eventually, "G": ast.Always}[op]
        return cls(random_formula(rng, depth - 1, atoms))
    cls2 = {"&": ast.And, "|": ast.Or, "->": ast.Implies, "U": ast.Until, "T": ast.Then}[op]
    return cls2(random_formula(rng, depth - 1, atoms), random_formula(rng, depth - 1, atoms))


class SpotDFA:
    """Spot's automaton on finite words, with its edges decided per valuation of our atoms."""

    def __init__(self, f: ast.Formula, atoms: Sequence[str]) -> None:
        ltl = spot.from_ltlf(spot_text(f))
        aut = spot.translate(ltl, "Buchi", "deterministic", "state-based")
        fin = spot.to_finite(aut)
        self.aut = spot.complete(fin)
        self.deterministic = bool(self.aut.prop_universal().is_true())
        self.n_states = int(self.aut.num_states())
        bdict = self.aut.get_dict()
        present = {str(ap) for ap in self.aut.ap()}
        n = len(atoms)
        cubes = []
        for v in range(1 << n):
            cube = spot.buddy.bddtrue
            for i, name in enumerate(atoms):
                if name not in present:
                    continue  # Spot simplified the atom away: the automaton ignores it
                var = bdict.varnum(spot.formula.ap(name))
                lit = spot.buddy.bdd_ithvar(var) if (v >> i) & 1 else spot.buddy.bdd_nithvar(var)
                cube = spot.buddy.bdd_and(cube, lit)
            cubes.append(cube)
        self.succ: list[list[frozenset[int]]] = []
        for s in range(self.n_states):
            row = []
            for cube in cubes:
                dsts = frozenset(
                    int(e.dst)
                    for e in self.aut.out(s)
                    if spot.buddy.bdd_and(e.cond, cube) != spot.buddy.bddfalse
                )
                row.append(dsts)
            self.succ.append(row)
        self.accepting = frozenset(
            s for s in range(self.n_states) if self.aut.state_is_accepting(s)
        )
        self.initial = int(self.aut.get_init_state_number())


def languages_equal(core: DFACore, ref: SpotDFA) -> tuple[bool, list[int] | None]:
    """Exact comparison on non-empty words: BFS over pairs (our state, Spot's state set).

    Returns (equal, a shortest counterexample word as valuations).
    """
    start = (0, frozenset({ref.initial}))
    parent: dict[tuple[int, frozenset[int]], tuple[tuple[int, frozenset[int]], int] | None]
    parent = {start: None}
    queue = deque([start])
    while queue:
        pair = queue.popleft()
        q, qs = pair
        for v in range(1 << core.n_atoms):
            nxt = (core.successor(q, v), frozenset().union(*(ref.succ[s][v] for s in qs)))
            if nxt in parent:
                continue
            parent[nxt] = (pair, v)
            if (nxt[0] in core.accepting) != any(s in ref.accepting for s in nxt[1]):
                word = [v]
                node = pair
                while parent[node] is not None:
                    prev, letter = parent[node]  # type: ignore[misc]
                    word.append(letter)
                    node = prev
                return False, word[::-1]
            queue.append(nxt)
    return True, None


def abcd_signature() -> object:
    """A signature with scalar fields xa..xd and predicates a..d: ``a`` iff ``xa > 0``."""
    from skillbank.spec import StateSignature

    return StateSignature.build(
        4,
        {"xa": 0, "xb": 1, "xc": 2, "xd": 3},
        {"a": "xa > 0", "b": "xb > 0", "c": "xc > 0", "d": ("xd > 0", False)},
    )
