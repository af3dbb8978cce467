"""One step of the automaton inside the augmented MDP: ``(q, s') -> (q', rho(s', D(q)), r)``.

Three evaluators compute the same thing at different costs:

* :class:`ProtocolTransition` calls the automaton's public methods (``step_batch``,
  ``d_robustness``, ``reward``): works for any automaton, a product FSPA included, but evaluates
  the atoms three times per step.
* :class:`FSPATransition` evaluates the atoms' robustness once, on plain floats
  (:mod:`skillbank.spec.scalar`), and reads the Boolean valuation off its signs, which the
  spec's contract makes exact (``rho > 0 => true``, ``true => rho >= 0``); only when some
  atom's robustness is exactly 0 (or NaN) is the exact truth evaluated.
  ``D(q)`` and the reward follow theory section 3 on plain floats.
* :class:`TableTransition` is for worlds with finitely many states (the grid world): the three
  quantities are tabulated per automaton state over all world states on first use, and a step
  is a lookup.

``tests/sim/test_fspa_env.py`` checks that the three agree.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Literal, Protocol

import numpy as np

from skillbank.arrays import Float64Array, ObservationArray
from skillbank.automata.fspa import FSPA
from skillbank.automata.protocol import Automaton

RewardMode = Literal["indicator", "dense"]


class Transition(Protocol):
    """``(q, s', index) -> (q', rho(s', D(q)), reward)``; ``index`` is the world state's number
    in a finite world (``None`` otherwise). ``s'`` is a 1-D float array (float32 or float64:
    its values are read as float64, which holds every float32 exactly)."""

    def __call__(
        self, q: int, state: ObservationArray, index: int | None = None
    ) -> tuple[int, float, float]:
        """The automaton's next state, ``rho(s', D(q))`` and the reward of reading ``state``."""
        ...


class ProtocolTransition:
    """Any automaton, through its public API (three atom evaluations per step)."""

    def __init__(self, automaton: Automaton, mode: RewardMode, step_penalty: float) -> None:
        self.automaton = automaton
        self.mode: RewardMode = mode
        self.step_penalty = step_penalty

    def __call__(
        self, q: int, state: ObservationArray, index: int | None = None
    ) -> tuple[int, float, float]:
        """:class:`Transition`, by batch calls of one row."""
        a = self.automaton
        qs = np.array([q], dtype=np.int64)
        s = np.asarray(state, dtype=np.float64)[None, :]
        reward = a.reward(qs, s, mode=self.mode, step_penalty=self.step_penalty)
        rho = a.d_robustness(qs, s)
        return int(a.step_batch(qs, s)[0]), float(rho[0]), float(reward[0])


class FSPATransition:
    """A single FSPA with one robustness evaluation per step (see the module docstring)."""

    def __init__(self, fspa: FSPA, mode: RewardMode, step_penalty: float) -> None:
        self.fspa = fspa
        self.mode: RewardMode = mode
        self.step_penalty = step_penalty
        self._next: list[list[int]] = fspa.next_table.tolist()
        self._signs = _sign_valuation(fspa.n_atoms)
        self._rho = fspa.atom_robustness_one
        # Per state: each clause of D(q) in the form the reward takes (see
        # skillbank.dnf.gated_dnf_robustness): its gating (non-actionable) literals as a bit
        # mask and the bits they need, and its actionable literals as (atom, positive).
        self._clauses: list[list[tuple[int, int, list[tuple[int, bool]]]]] = []
        for q in range(fspa.n_states):
            row = []
            for clause in fspa.D(q):
                acts = [(a, bool(p)) for a, p in clause if fspa.actionable[a]]
                if not acts:
                    continue
                gates = [(a, bool(p)) for a, p in clause if not fspa.actionable[a]]
                mask = sum(1 << a for a, _ in gates)
                want = sum(1 << a for a, p in gates if p)
                row.append((mask, want, acts))
            self._clauses.append(row)

    def __call__(
        self, q: int, state: ObservationArray, index: int | None = None
    ) -> tuple[int, float, float]:
        """:class:`Transition` on plain floats: for a handful of atoms numpy's per-call cost
        would dominate."""
        values: list[float] = state.tolist()
        rho = self._rho(values)
        valuation = self._valuation(values, rho)
        d_rho = self._d_rho(q, valuation, rho)
        if self.mode == "indicator":
            reward = (1.0 if d_rho > 0.0 else 0.0) - self.step_penalty
        else:  # dense; no clause left gives 0
            reward = (0.0 if d_rho == -math.inf else d_rho) - self.step_penalty
        return self._next[q][valuation], d_rho, reward

    def _valuation(self, values: list[float], rho: Sequence[float]) -> int:
        """The atoms' truth as bits, from the robustness signs (exactly where a sign is 0)."""
        valuation = self._signs(rho)
        if valuation < 0:  # on a predicate's boundary (or NaN) the sign does not decide
            return self.fspa.valuation_one(values)  # the exact truth
        return valuation

    def _d_rho(self, q: int, valuation: int, rho: Sequence[float]) -> float:
        """``rho(D(q))``: the max over the clauses in force of the min over their actionable
        literals (theory sec. 3); NaN propagates as in numpy's minimum and maximum."""
        d_rho = -math.inf
        for mask, want, acts in self._clauses[q]:
            if valuation & mask != want:
                continue  # a non-actionable literal is false here: the clause is not in force
            value = math.inf
            for atom, positive in acts:
                r = rho[atom] if positive else -rho[atom]
                if r < value or r != r:
                    value = r
                    if r != r:
                        break
            if value > d_rho or value != value:
                d_rho = value
                if value != value:
                    break
        return d_rho


@functools.cache
def _sign_valuation(n_atoms: int) -> Callable[[Sequence[float]], int]:
    """``rho -> valuation``: bit ``i`` set where ``rho[i] > 0``, or ``-1`` when some ``rho[i]``
    is 0 or NaN (its sign does not decide the atom). One expression per atom count, unrolled:
    the loop it replaces cost more than the atoms' robustness on a single state."""
    names = [f"r{i}" for i in range(n_atoms)]
    if not names:
        return lambda rho: 0
    bits = " | ".join(f"((r{i} > 0.0) << {i})" for i in range(n_atoms))
    undecided = " or ".join([f"not r{i} or r{i} != r{i}" for i in range(n_atoms)])
    source = "\n".join(
        [
            "def valuation(rho):",
            f"    {', '.join(names)}, = rho",
            f"    if {undecided}:",
            "        return -1",
            f"    return {bits}",
        ]
    )
    namespace: dict[str, Callable[[Sequence[float]], int]] = {}
    exec(compile(source, f"<skillbank valuation of {n_atoms} atoms>", "exec"), namespace)
    return namespace["valuation"]


class TableTransition:
    """A finite world: per automaton state, the step's results tabulated over world states."""

    def __init__(
        self, automaton: Automaton, states: Float64Array, mode: RewardMode, step_penalty: float
    ) -> None:
        self.automaton = automaton
        self.states = np.asarray(states, dtype=np.float64)
        self.mode: RewardMode = mode
        self.step_penalty = step_penalty
        self._rows: dict[int, tuple[list[int], list[float], list[float]]] = {}
        self._fallback = ProtocolTransition(automaton, mode, step_penalty)

    def _row(self, q: int) -> tuple[list[int], list[float], list[float]]:
        row = self._rows.get(q)
        if row is None:
            a = self.automaton
            qs = np.full(len(self.states), q, dtype=np.int64)
            nxt = a.step_batch(qs, self.states)
            rho = a.d_robustness(qs, self.states)
            rew = a.reward(qs, self.states, mode=self.mode, step_penalty=self.step_penalty)
            row = ([int(v) for v in nxt], [float(v) for v in rho], [float(v) for v in rew])
            self._rows[q] = row
        return row

    def __call__(
        self, q: int, state: ObservationArray, index: int | None = None
    ) -> tuple[int, float, float]:
        """:class:`Transition` from the table of world state ``index`` (computed otherwise)."""
        if index is None:
            return self._fallback(q, state)
        nxt, rho, rew = self._row(q)
        return nxt[index], rho[index], rew[index]


def make_transition(
    automaton: Automaton,
    mode: RewardMode,
    step_penalty: float,
    finite_states: Float64Array | None = None,
) -> Transition:
    """The fastest evaluator that fits: a table for finite worlds, the one-pass FSPA evaluator
    for a single FSPA, the public API otherwise."""
    if finite_states is not None:
        return TableTransition(automaton, finite_states, mode, step_penalty)
    if isinstance(automaton, FSPA):
        return FSPATransition(automaton, mode, step_penalty)
    return ProtocolTransition(automaton, mode, step_penalty)
