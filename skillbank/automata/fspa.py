"""The FSPA (theory sec. 2-3): a minimal DFA over predicate valuations, with rewards.

States are ints ``0 .. n_states-1`` (0 is initial). Guards decide transitions exactly through
their truth tables; robustness follows their minimal DNFs. ``D(q)`` is the disjunction of the
guards to the states of ``Omega(q) = {q' != q, q' not the trap}``, as a minimal DNF.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from skillbank import budget
from skillbank.arrays import Float64Array as FloatArray
from skillbank.automata.guards import DNFClauses, Guard, full_table, minimal_dnf
from skillbank.automata.translate import DFACore, translate
from skillbank.dnf import gated_dnf_robustness
from skillbank.errors import AutomatonError, ShapeError
from skillbank.spec import ast
from skillbank.spec.compile import CompiledAtoms, compile_atoms
from skillbank.spec.signature import StateSignature

RewardMode = Literal["indicator", "dense"]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class Edge:
    """An edge ``src -> dst`` with its guard (self-loops included)."""

    src: int
    dst: int
    guard: Guard


def table_bits(table: int, n_atoms: int) -> NDArray[np.bool_]:
    """The truth table as a bool array indexed by valuation (length ``2**n_atoms``)."""
    size = 1 << n_atoms
    raw = np.frombuffer(table.to_bytes(max(1, (size + 7) // 8), "little"), dtype=np.uint8)
    return np.unpackbits(raw, bitorder="little")[:size].astype(bool)


def valuations(truth: NDArray[np.bool_]) -> IntArray:
    """Valuation ints from atom truth values: ``(..., n_atoms) bool -> (...)`` int64."""
    weights = np.left_shift(np.int64(1), np.arange(truth.shape[-1], dtype=np.int64))
    out: IntArray = (truth.astype(np.int64) * weights).sum(axis=-1, dtype=np.int64)
    return out


def dnf_robustness(clauses: DNFClauses, rho: FloatArray) -> FloatArray:
    """``max_i min_j rho(l_ij)`` over rows of atom robustness (``-inf`` with no clause).

    A negative literal's robustness is ``-rho`` (theory sec. 1); an empty clause is ``true``.
    """
    out = np.full(rho.shape[:-1], -np.inf)
    for clause in clauses:
        value = np.full(rho.shape[:-1], np.inf)
        for atom, positive in clause:
            value = np.minimum(value, rho[..., atom] if positive else -rho[..., atom])
        out = np.maximum(out, value)
    return out


def rewards_from_robustness(rho: FloatArray, mode: str, step_penalty: float) -> FloatArray:
    """theory sec. 3: ``1(rho > 0) - penalty`` or ``rho - penalty`` (0 where no clause)."""
    if mode == "indicator":
        return (rho > 0).astype(np.float64) - step_penalty
    if mode == "dense":
        return np.where(np.isneginf(rho), 0.0, rho) - step_penalty
    raise AutomatonError(f"unknown reward mode {mode!r}; expected 'indicator' or 'dense'")


@dataclass(frozen=True, eq=False)
class FSPA:
    """A deterministic, complete, minimal FSPA over a state signature.

    Build one with :func:`to_fspa` or :meth:`from_json`. ``q_t`` is the state after reading
    ``s_0 .. s_t``; a trajectory is accepted iff its last state is accepting.
    """

    signature: StateSignature
    formula_text: str
    atom_formulas: tuple[ast.AtomicFormula, ...]
    core: DFACore
    edges: tuple[Edge, ...]
    atoms: tuple[str, ...] = field(init=False)
    actionable: tuple[bool, ...] = field(init=False)
    initial: int = field(init=False, default=0)
    accepting: frozenset[int] = field(init=False)
    final: frozenset[int] = field(init=False)
    trap: int | None = field(init=False)
    _next: IntArray = field(init=False, repr=False)
    _d: tuple[DNFClauses, ...] = field(init=False, repr=False)
    _compiled: CompiledAtoms = field(init=False, repr=False)

    def __post_init__(self) -> None:
        setter = object.__setattr__
        setter(self, "atoms", tuple(ast_text(a) for a in self.atom_formulas))
        setter(
            self, "actionable", tuple(self.signature.is_actionable(a) for a in self.atom_formulas)
        )
        setter(self, "accepting", self.core.accepting)
        setter(self, "final", self.core.final_states())
        setter(self, "trap", self.core.trap_state())
        n = self.core.n_atoms
        nxt = np.zeros((self.core.n_states, 1 << n), dtype=np.int64)
        for q, out in enumerate(self.core.transitions):
            for dst, table in out:
                nxt[q, table_bits(table, n)] = dst
        setter(self, "_next", nxt)
        d = []
        for q, out in enumerate(self.core.transitions):
            budget.check_time()
            table = 0
            for dst, t in out:
                if dst != q and dst != self.trap:
                    table |= t
            d.append(minimal_dnf(table, n))
        setter(self, "_d", tuple(d))
        setter(self, "_compiled", compile_atoms(self.atom_formulas, self.signature))

    # -- structure ------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Number of automaton states (the trap, if any, included)."""
        return self.core.n_states

    @property
    def n_atoms(self) -> int:
        """Number of atomic propositions the guards read."""
        return self.core.n_atoms

    @property
    def encoding_dim(self) -> int:
        """Length of :meth:`encode`'s one-hot vectors."""
        return self.core.n_states

    @property
    def next_table(self) -> IntArray:
        """``next_table[q, v]``: the successor of ``q`` under valuation ``v`` (read-only view)."""
        view = self._next.view()
        view.flags.writeable = False
        return view

    def D(self, q: int) -> DNFClauses:
        """``D(q) = OR_{q' in Omega(q)} b(q, q')`` as a minimal DNF of (atom, positive)."""
        return self._d[self._check_state(q)]

    def is_accepting(self, q: int) -> bool:
        """Whether a trajectory that ends in ``q`` satisfies the formula."""
        return self._check_state(q) in self.accepting

    def is_final(self, q: int) -> bool:
        """Accepting with only accepting states reachable: the task is done at ``q``."""
        return self._check_state(q) in self.final

    def is_trap(self, q: int) -> bool:
        """Whether ``q`` is the merged trap (no accepting state reachable)."""
        return self._check_state(q) == self.trap

    def is_terminal(self, q: int) -> bool:
        """Final or trap: the episode may stop here."""
        return self.is_final(q) or self.is_trap(q)

    def non_terminal_states(self) -> tuple[int, ...]:
        """The states that are neither final nor the trap, ascending."""
        return tuple(q for q in range(self.n_states) if not self.is_terminal(q))

    def _check_state(self, q: int) -> int:
        if not isinstance(q, int | np.integer) or not 0 <= int(q) < self.n_states:
            raise AutomatonError(f"no automaton state {q!r} (states are 0..{self.n_states - 1})")
        return int(q)

    def _check_states(self, qs: object) -> IntArray:
        array = np.asarray(qs)
        if array.dtype.kind not in "iu":
            raise AutomatonError(f"automaton states must be integers, got dtype {array.dtype}")
        if array.size and (array.min() < 0 or array.max() >= self.n_states):
            raise AutomatonError(f"automaton states must lie in 0..{self.n_states - 1}")
        return array.astype(np.int64, copy=False)

    # -- stepping -------------------------------------------------------------------------
    def valuation(self, states: object) -> IntArray:
        """Valuation ints of MDP states: ``(..., dim) -> (...)``."""
        return valuations(self._compiled.truth(states))

    @property
    def atom_robustness_one(self) -> Callable[[Sequence[float]], list[float]]:
        """``rho(s, atom_i)`` of one state given as floats, on plain floats (no numpy)."""
        return self._compiled.robustness_one

    def valuation_one(self, state: Sequence[float]) -> int:
        """The valuation int of one state given as floats (bit ``i``: atom ``i`` is true)."""
        return sum(1 << i for i, true in enumerate(self._compiled.truth_one(state)) if true)

    def atom_robustness(self, states: object) -> FloatArray:
        """``rho(s, atom_i)``: ``(..., dim) -> (..., n_atoms)``."""
        return self._compiled.robustness(states)

    def step(self, q: int, state: object) -> int:
        """The state after reading one MDP state ``state`` (shape ``(dim,)``) from ``q``."""
        v = self.valuation(np.asarray(state, dtype=np.float64)[None, :])
        return int(self._next[self._check_state(q), int(v[0])])

    def step_batch(self, qs: object, states: object) -> IntArray:
        """Vectorised :meth:`step`: ``qs (n,)``, ``states (n, dim)`` -> ``(n,)``."""
        q_arr = self._check_states(qs)
        v = self.valuation(states)
        if v.shape != q_arr.shape:
            raise ShapeError(
                f"{q_arr.shape[0] if q_arr.ndim else 1} automaton states for "
                f"states of shape {np.asarray(states).shape}"
            )
        return self._next[q_arr, v]

    def run(self, traj: object) -> IntArray:
        """States ``q_0 .. q_T`` after reading each prefix of ``traj (T, dim)``."""
        v = self.valuation(traj)
        if v.ndim != 1 or v.shape[0] == 0:
            raise ShapeError(f"a trajectory must have shape (T >= 1, {self.signature.dim})")
        out = np.empty(v.shape[0], dtype=np.int64)
        q = self.initial
        for t, val in enumerate(v.tolist()):
            q = int(self._next[q, val])
            out[t] = q
        return out

    def accepts(self, traj: object) -> bool | NDArray[np.bool_]:
        """Whether ``traj (T, dim)`` satisfies the formula; ``(batch, T, dim)`` -> ``(batch,)``."""
        v = self.valuation(traj)
        if v.ndim == 1:
            return bool(int(self.run(traj)[-1]) in self.accepting)
        if v.ndim != 2 or v.shape[1] == 0:
            raise ShapeError(f"trajectories must have shape (batch, T >= 1, {self.signature.dim})")
        qs = np.zeros(v.shape[0], dtype=np.int64)
        for t in range(v.shape[1]):
            qs = self._next[qs, v[:, t]]
        acc = np.zeros(self.n_states, dtype=bool)
        acc[list(self.accepting)] = True
        return acc[qs]

    # -- robustness and reward ------------------------------------------------------------
    def d_robustness(self, qs: object, states: object, actionable_only: bool = True) -> FloatArray:
        """``rho(s, D(q)) = max_i min_j rho(s, l_ij)``; ``-inf`` where ``D(q)`` has no clause.

        With ``actionable_only`` (the reward's form) each clause takes the min over its
        actionable literals, counts only where its non-actionable literals hold at ``s``
        (:func:`gated_dnf_robustness`), and is dropped if it has no actionable literal.
        """
        q_arr = self._check_states(qs)
        rho = self.atom_robustness(states)
        if rho.shape[:-1] != q_arr.shape:
            raise ShapeError(
                f"automaton states {q_arr.shape} and MDP states {rho.shape[:-1]} do not match"
            )
        truth = self._compiled.truth(states) if actionable_only else None
        out = np.full(q_arr.shape, -np.inf)
        for q in np.unique(q_arr).tolist():
            mask = q_arr == q
            if truth is None:
                out[mask] = dnf_robustness(self.D(q), rho[mask])
            else:
                out[mask] = gated_dnf_robustness(self.D(q), rho[mask], truth[mask], self.actionable)
        return out

    def reward(
        self,
        qs: object,
        next_states: object,
        mode: str = "indicator",
        step_penalty: float = 0.0,
    ) -> FloatArray:
        """theory sec. 3: ``r = 1(rho(s', D(q)) > 0)`` or ``rho(s', D(q))``, minus a penalty.

        With no clause left in ``D(q)`` the reward is ``0 - step_penalty``.
        """
        rho = self.d_robustness(qs, next_states)
        return rewards_from_robustness(rho, mode, step_penalty)

    def encode(self, qs: object) -> NDArray[np.float32]:
        """One-hot encoding of automaton states: ``(n,) -> (n, n_states)`` float32."""
        q_arr = np.atleast_1d(self._check_states(qs))
        out = np.zeros((q_arr.shape[0], self.n_states), dtype=np.float32)
        out[np.arange(q_arr.shape[0]), q_arr] = 1.0
        return out

    # -- serialised forms -----------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        """Canonical JSON-safe document (see :mod:`skillbank.automata.serialize`)."""
        from skillbank.automata.serialize import fspa_to_json  # noqa: PLC0415 (a cycle: that module imports this one)

        return fspa_to_json(self)

    @staticmethod
    def from_json(data: Any, signature: StateSignature | None = None) -> FSPA:
        """Read :meth:`to_json`'s document back, validating it (AutomatonError otherwise)."""
        from skillbank.automata.serialize import fspa_from_json  # noqa: PLC0415 (a cycle: that module imports this one)

        return fspa_from_json(data, signature)

    def to_dot(self) -> str:
        """Graphviz text with readable guards."""
        from skillbank.automata.serialize import fspa_to_dot  # noqa: PLC0415 (a cycle: that module imports this one)

        return fspa_to_dot(self)


def ast_text(atom: ast.AtomicFormula) -> str:
    """The printed text of an atom."""
    return atom.name if isinstance(atom, ast.Atom) else str(atom)


def edges_of(core: DFACore) -> tuple[Edge, ...]:
    """The edges of a core automaton, guards minimised, in (src, dst) order."""
    out = []
    for q, transitions in enumerate(core.transitions):
        for dst, table in transitions:
            budget.check_time()
            out.append(Edge(q, dst, Guard.from_table(table, core.n_atoms)))
    return tuple(out)


def check_guard_work(n_edges: int, n_states: int, n_atoms: int) -> None:
    """Refuse, before any guard is minimised, an automaton whose guards (one per edge) and
    ``D(q)`` (one per state) span more truth-table bits than the work budget allows."""
    budget.check_size("guard_work", (n_edges + n_states) << n_atoms)


def to_fspa(formula: ast.Formula, signature: StateSignature) -> FSPA:
    """The minimal FSPA of a TLTL formula (LTLf semantics, strong ``X``).

    :raises UnknownPredicateError: a predicate the signature does not define.
    :raises AutomatonError: more than ``MAX_ATOMS`` distinct predicates.
    :raises WorkLimitError: beyond the current work budget (:mod:`skillbank.budget`).
    """
    signature.check(formula)
    atom_formulas = ast.atoms(formula)
    core = translate(formula, tuple(ast_text(a) for a in atom_formulas))
    return fspa_of_core(signature, formula, atom_formulas, core)


def fspa_of_core(
    signature: StateSignature,
    formula: ast.Formula,
    atom_formulas: tuple[ast.AtomicFormula, ...],
    core: DFACore,
) -> FSPA:
    """The FSPA of ``formula`` from its translated ``core``: the guards minimised, within the
    work budget (:func:`check_guard_work`)."""
    n_edges = sum(len(out) for out in core.transitions)
    check_guard_work(n_edges, core.n_states, core.n_atoms)
    return FSPA(signature, str(formula), atom_formulas, core, edges_of(core))


__all__ = ["FSPA", "Edge", "check_guard_work", "fspa_of_core", "full_table", "to_fspa"]
