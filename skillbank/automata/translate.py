"""TLTL -> minimal deterministic automaton over valuations, by formula progression.

The result is a :class:`DFACore`: propositional, over the formula's atoms indexed in sorted
printed order, deterministic and complete (the guards out of each state partition the
``2**n`` valuations), minimal, with states numbered canonically (breadth first from the initial
state, successors in the order of the smallest valuation that leads to them).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass

from skillbank import budget
from skillbank.automata._dd import ProgressionDD
from skillbank.automata._formula import DNF, FormulaTable
from skillbank.automata.guards import cube_table, full_table
from skillbank.errors import AutomatonError
from skillbank.spec import ast

logger = logging.getLogger(__name__)

#: Translation refuses formulas with more atoms than this (truth tables have 2**n bits).
MAX_ATOMS = 16

#: Per state: (destination, truth table of the valuations leading there), sorted by destination.
Transitions = tuple[tuple[int, int], ...]


@dataclass(frozen=True, slots=True)
class DFACore:
    """A complete DFA over valuations of ``n_atoms`` atoms; the initial state is 0.

    ``accepting`` says, for every state, whether a trajectory that ends there satisfies the
    formula. The initial state's flag only matters when the state is re-entered, since the
    empty trajectory is never asked about.
    """

    n_atoms: int
    transitions: tuple[Transitions, ...]
    accepting: frozenset[int]

    @property
    def n_states(self) -> int:
        """Number of states (one transition row each)."""
        return len(self.transitions)

    def successor(self, q: int, valuation: int) -> int:
        """The state reached from ``q`` under ``valuation``."""
        for dst, table in self.transitions[q]:
            if (table >> valuation) & 1:
                return dst
        raise AutomatonError(f"state {q} has no edge for valuation {valuation} (incomplete)")

    def final_states(self) -> frozenset[int]:
        """Accepting states from which every reachable state is accepting (absorbing)."""
        final = set(self.accepting)
        changed = True
        while changed:
            changed = False
            for q in list(final):
                if any(dst not in final for dst, _ in self.transitions[q]):
                    final.discard(q)
                    changed = True
        return frozenset(final)

    def trap_state(self) -> int | None:
        """The rejecting sink, if any (in a minimal DFA it is unique)."""
        for q, edges in enumerate(self.transitions):
            if q not in self.accepting and all(dst == q for dst, _ in edges):
                return q
        return None


def translate(formula: ast.Formula, atom_texts: tuple[str, ...]) -> DFACore:
    """Minimal complete DFA of ``formula`` (LTLf, strong X) over the given sorted atoms.

    ``q_t`` is the state after reading ``s_0 .. s_t``; the word is accepted iff ``q_T`` is
    accepting, i.e. iff the residual obligation holds on the empty rest of the trace. The
    states explored are bounded by the current work budget (:mod:`skillbank.budget`).
    """
    n = len(atom_texts)
    if n > MAX_ATOMS:
        raise AutomatonError(
            f"the formula has {n} distinct predicates; at most {MAX_ATOMS} are supported"
        )
    table = FormulaTable(n)
    root = table.from_ast(formula, {text: i for i, text in enumerate(atom_texts)})
    transitions, accepting = _explore(table, table.initial_state(root))
    core = _minimise_with_free_start(n, transitions, accepting)
    logger.debug("translated %s: %d states", formula, core.n_states)
    return core


def _explore(table: FormulaTable, start: DNF) -> tuple[list[dict[int, int]], list[bool]]:
    ids: dict[DNF, int] = {start: 0}
    order: list[DNF] = [start]
    transitions: list[dict[int, int]] = []
    n = table.n_atoms
    dd = ProgressionDD(table)
    i = 0
    while i < len(order):
        budget.check_time()
        state = order[i]
        i += 1
        out: dict[int, int] = {}
        for succ, lits in dd.paths(dd.successors(state)):
            dst = ids.get(succ)
            if dst is None:
                dst = ids[succ] = len(order)
                order.append(succ)
                budget.check_size("automaton_states", len(order))
            out[dst] = out.get(dst, 0) | cube_table(lits, n)
        transitions.append(out)
    accepting = [table.accepts_empty(s) for s in order]
    return transitions, accepting


def _minimise_with_free_start(
    n: int, transitions: list[dict[int, int]], accepting: list[bool]
) -> DFACore:
    """Minimise, letting the start's acceptance be whichever gives fewer states.

    The empty word is never asked about, so the start's own flag is free; when the start is
    re-entered its flag matters, so the free copy is a separate state then.
    """
    start = 0
    if any(0 in out for out in transitions):
        start = len(transitions)
        transitions = [*transitions, dict(transitions[0])]
        accepting = [*accepting, False]
    best: DFACore | None = None
    for flag in (False, True):
        flags = list(accepting)
        flags[start] = flag
        core = _minimise(n, transitions, flags, start)
        if best is None or core.n_states < best.n_states:
            best = core
    if best is None:  # pragma: no cover - the loop runs twice
        raise AutomatonError("minimisation produced no automaton")
    return best


def _minimise(
    n: int, transitions: list[dict[int, int]], accepting: list[bool], start: int
) -> DFACore:
    """Moore partition refinement, then canonical breadth-first renumbering."""
    reachable = _reachable(transitions, start)
    cls = {q: int(accepting[q]) for q in reachable}
    n_classes = len(set(cls.values()))
    while True:
        signatures: dict[tuple[object, ...], int] = {}
        new_cls: dict[int, int] = {}
        for q in sorted(reachable):
            merged: dict[int, int] = {}
            for dst, table in transitions[q].items():
                merged[cls[dst]] = merged.get(cls[dst], 0) | table
            sig = (cls[q], tuple(sorted(merged.items())))
            new_cls[q] = signatures.setdefault(sig, len(signatures))
        cls = new_cls
        if len(signatures) == n_classes:
            break
        n_classes = len(signatures)
    quotient: dict[int, dict[int, int]] = {}
    for q in reachable:
        out: dict[int, int] = {}
        for dst, table in transitions[q].items():
            out[cls[dst]] = out.get(cls[dst], 0) | table
        quotient[cls[q]] = out
    acc_cls = {cls[q] for q in reachable if accepting[q]}
    return _canonical(n, quotient, acc_cls, cls[start])


def _reachable(transitions: list[dict[int, int]], start: int) -> set[int]:
    seen = {start}
    stack = [start]
    while stack:
        q = stack.pop()
        for dst in transitions[q]:
            if dst not in seen:
                seen.add(dst)
                stack.append(dst)
    return seen


def _lowest_valuation(table: int) -> int:
    return (table & -table).bit_length() - 1


def _canonical(n: int, graph: dict[int, dict[int, int]], acc: set[int], start: int) -> DFACore:
    """Breadth-first numbering from the start, successors by their smallest valuation."""
    number = {start: 0}
    order = [start]
    queue = deque([start])
    while queue:
        q = queue.popleft()
        for dst, _ in sorted(graph[q].items(), key=lambda item: _lowest_valuation(item[1])):
            if dst not in number:
                number[dst] = len(order)
                order.append(dst)
                queue.append(dst)
    full = full_table(n)
    transitions = []
    for q in order:
        edges = tuple(sorted((number[d], t & full) for d, t in graph[q].items()))
        transitions.append(edges)
    return DFACore(n, tuple(transitions), frozenset(number[q] for q in acc))
