"""Product FSPAs (theory sec. 4): states ``(q_1, .., q_n)``, acceptance a positive formula.

Product states are ints in order of discovery (0 = initial). A product state is *final* when
the acceptance formula holds with "component final" for each component, and a *trap* when it
fails even with every untrapped component final; traps are merged into one state, and terminal
states are absorbing. Both are decided from the components' flags, the same way in the lazy and
the eager mode.

``D(q)`` is the structural disjunction of the relevant components' ``D_i(q_i)``, never
re-simplified, so that ``rho(s, D(q)) = max_i rho(s, D_i(q_i))`` holds exactly.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from functools import reduce

import numpy as np
from numpy.typing import NDArray

from skillbank import budget
from skillbank.acceptance import Acceptance
from skillbank.arrays import Float64Array as FloatArray
from skillbank.automata.fspa import (
    FSPA,
    IntArray,
    dnf_robustness,
    rewards_from_robustness,
    valuations,
)
from skillbank.automata.guards import DNFClauses
from skillbank.dnf import gated_dnf_robustness
from skillbank.errors import AutomatonError, ShapeError
from skillbank.spec import ast
from skillbank.spec.compile import compile_atoms

logger = logging.getLogger(__name__)

_MAX_KEY = 1 << 62  # product keys are mixed-radix int64
_DENSE_KEYS = 1 << 24  # up to this many keys the eager search indexes them in an array
_MAX_RENDER_ATOMS = 12


def product(
    fspas: Sequence[FSPA], acceptance: Acceptance | str | object, lazy: bool = False
) -> ProductFSPA:
    """The product of ``fspas`` under ``acceptance`` (an :class:`Acceptance`, text or tree).

    ``lazy=False`` explores every reachable product state now; ``lazy=True`` materialises
    states as :meth:`ProductFSPA.step` reaches them. Either way the states materialised are
    bounded by the current work budget (:mod:`skillbank.budget`).

    :raises AutomatonError: no component, different signatures, or an acceptance formula that
        names a missing component.
    """
    if isinstance(acceptance, str):
        acc = Acceptance.parse(acceptance)
    else:
        acc = Acceptance.tree(acceptance)
    return ProductFSPA(tuple(fspas), acc, lazy=lazy)


class ProductFSPA:
    """The product automaton; a lazy one grows its state table as it is stepped."""

    def __init__(self, components: tuple[FSPA, ...], acceptance: Acceptance, lazy: bool) -> None:
        _check_components(components)
        acceptance.check(len(components))
        self.components = components
        self.acceptance = acceptance
        self.lazy = lazy
        self.signature = components[0].signature
        self.initial = 0
        union: dict[str, ast.AtomicFormula] = {}
        for c in components:
            union.update(zip(c.atoms, c.atom_formulas, strict=True))
        self.atoms: tuple[str, ...] = tuple(sorted(union))
        self.atom_formulas = tuple(union[t] for t in self.atoms)
        self.actionable = tuple(self.signature.is_actionable(a) for a in self.atom_formulas)
        position = {t: i for i, t in enumerate(self.atoms)}
        self._proj = [np.array([position[t] for t in c.atoms], dtype=np.int64) for c in components]
        self._compiled = compile_atoms(self.atom_formulas, self.signature)
        self._strides = _strides([c.n_states for c in components])
        self._offsets = np.cumsum([0] + [c.n_states for c in components])[:-1]
        self._comp_final = [np.isin(np.arange(c.n_states), list(c.final)) for c in components]
        self._comp_trap = [
            np.arange(c.n_states) == (c.trap if c.trap is not None else -1) for c in components
        ]
        self._next_lists = [c.next_table.tolist() for c in components]
        self._bit_lists = [[(int(j), k) for k, j in enumerate(p)] for p in self._proj]
        self._key_to_id: dict[int, int] = {}
        self._tuples: list[tuple[int, ...]] = []
        self._tuple_array = np.zeros((16, len(components)), dtype=np.int64)
        self._terminal: list[bool] = []
        self._final: list[bool] = []
        self._trap_flags: list[bool] = []
        self._relevant: list[tuple[int, ...]] = []
        self._clauses: dict[int, DNFClauses] = {}
        self.trap: int | None = None
        self._materialise(self._key(tuple(c.initial for c in components)))
        if not lazy:
            self.explore()

    # -- state table ----------------------------------------------------------------------
    def _key(self, states: Sequence[int]) -> int:
        return sum(int(q) * s for q, s in zip(states, self._strides, strict=True))

    def _decode(self, key: int) -> tuple[int, ...]:
        return tuple(
            (key // s) % c.n_states for s, c in zip(self._strides, self.components, strict=True)
        )

    def _materialise(self, key: int) -> int:
        found = self._key_to_id.get(key)
        if found is not None:
            return found
        states = self._decode(key)
        n = len(states)
        fmask = sum(1 << i for i in range(n) if self._comp_final[i][states[i]])
        tmask = sum(1 << i for i in range(n) if self._comp_trap[i][states[i]])
        status = self.acceptance.status(n, fmask, tmask)
        is_trap = status.trap
        if is_trap and self.trap is not None:
            self._key_to_id[key] = self.trap
            return self.trap
        q = len(self._tuples)
        budget.check_size("product_states", q + 1)
        self._key_to_id[key] = q
        self._tuples.append(states)
        if q >= self._tuple_array.shape[0]:
            grown = np.zeros((2 * q, n), dtype=np.int64)
            grown[:q] = self._tuple_array[:q]
            self._tuple_array = grown
        self._tuple_array[q] = states
        self._final.append(status.final)
        self._trap_flags.append(is_trap)
        self._terminal.append(status.terminal)
        self._relevant.append(status.relevant)
        if is_trap:
            self.trap = q
        return q

    def explore(self, max_states: int | None = None) -> int:
        """Materialise every reachable product state (breadth first); returns ``n_states``.

        Components that share no atom move independently, so the successors of a state are
        the Cartesian product of those of each group of components linked by shared atoms.
        """
        groups = _atom_groups([list(p) for p in self._proj])
        total = reduce(lambda a, b: a * b, (c.n_states for c in self.components), 1)
        dense = np.full(total, -1, dtype=np.int64) if total <= _DENSE_KEYS else None
        if dense is not None:
            for key, q in self._key_to_id.items():
                dense[key] = q
        i = 0
        while i < len(self._tuples):
            budget.check_time()
            if max_states is not None and len(self._tuples) >= max_states:
                break
            if not self._terminal[i]:
                keys = self._successor_keys(self._tuples[i], groups)
                if dense is not None:
                    new = np.unique(keys[dense[keys] < 0])
                else:
                    new = np.array(
                        [k for k in np.unique(keys).tolist() if k not in self._key_to_id],
                        dtype=np.int64,
                    )
                for key in new.tolist():
                    q = self._materialise(key)
                    if dense is not None:
                        dense[key] = q
            i += 1
        logger.debug("product explored: %d states", len(self._tuples))
        return len(self._tuples)

    def _successor_keys(self, states: tuple[int, ...], groups: list[list[int]]) -> IntArray:
        partials = []
        for comps in groups:
            atoms = sorted({int(a) for i in comps for a in self._proj[i]})
            local = {a: k for k, a in enumerate(atoms)}
            u = np.arange(1 << len(atoms), dtype=np.int64)
            keys = np.zeros_like(u)
            for i in comps:
                v = np.zeros_like(u)
                for k, atom in enumerate(self._proj[i].tolist()):
                    v |= ((u >> local[atom]) & 1) << k
                keys += self.components[i].next_table[states[i], v] * self._strides[i]
            partials.append(np.unique(keys))
        return reduce(lambda a, b: np.add.outer(a, b).ravel(), partials)

    # -- structure ------------------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """Product states materialised so far (all reachable ones for an eager product)."""
        return len(self._tuples)

    @property
    def encoding_dim(self) -> int:
        """Length of :meth:`encode`'s vectors: the sum of the components' state counts."""
        return int(sum(c.n_states for c in self.components))

    def component_states(self, q: int) -> tuple[int, ...]:
        """``(q_1, .., q_n)`` of product state ``q`` (for the trap: the first trapped tuple)."""
        return self._tuples[self._check_state(q)]

    def state_id(self, states: Sequence[int]) -> int:
        """The product state of a tuple of component states, if it has been reached."""
        key = self._key(states) if len(states) == len(self.components) else -1
        found = self._key_to_id.get(key)
        if found is None:
            raise AutomatonError(f"{tuple(states)} is not a product state reached so far")
        return found

    def relevant(self, q: int) -> tuple[int, ...]:
        """Components still relevant at ``q``: undecided and able to change the outcome."""
        return self._relevant[self._check_state(q)]

    def is_final(self, q: int) -> bool:
        """Whether the acceptance formula holds with the components' final flags."""
        return self._final[self._check_state(q)]

    def is_trap(self, q: int) -> bool:
        """True at the trap: acceptance fails even with every untrapped component final."""
        return self._trap_flags[self._check_state(q)]

    def is_terminal(self, q: int) -> bool:
        """Final or trap: absorbing, and the episode may stop here."""
        return self._terminal[self._check_state(q)]

    def is_accepting(self, q: int) -> bool:
        """The acceptance formula over the components' accepting flags."""
        states = self._tuples[self._check_state(q)]
        mask = sum(1 << i for i, c in enumerate(self.components) if states[i] in c.accepting)
        return self.acceptance.evaluate_mask(mask)

    def non_terminal_states(self) -> tuple[int, ...]:
        """Non-terminal product states (for a lazy product: those materialised so far)."""
        return tuple(q for q, t in enumerate(self._terminal) if not t)

    def _check_state(self, q: int) -> int:
        if not isinstance(q, int | np.integer) or not 0 <= int(q) < len(self._tuples):
            raise AutomatonError(f"no product state {q!r} (states are 0..{self.n_states - 1})")
        return int(q)

    def _check_states(self, qs: object) -> IntArray:
        array = np.asarray(qs)
        if array.dtype.kind not in "iu":
            raise AutomatonError(f"product states must be integers, got dtype {array.dtype}")
        if array.size and (array.min() < 0 or array.max() >= len(self._tuples)):
            raise AutomatonError(f"product states must lie in 0..{self.n_states - 1}")
        return array.astype(np.int64, copy=False)

    # -- stepping -------------------------------------------------------------------------
    def step(self, q: int, state: object) -> int:
        """The product state after reading ``state (dim,)``; terminal states are absorbing."""
        q = self._check_state(q)
        if self._terminal[q]:
            return q
        bits = self._compiled.truth(np.asarray(state, dtype=np.float64)[None, :])[0].tolist()
        key = 0
        for i, qi in enumerate(self._tuples[q]):
            v = 0
            for j, k in self._bit_lists[i]:
                if bits[j]:
                    v |= 1 << k
            key += self._next_lists[i][qi][v] * self._strides[i]
        return self._materialise(key)

    def step_batch(self, qs: object, states: object) -> IntArray:
        """Vectorised :meth:`step`: ``qs (n,)``, ``states (n, dim)`` -> ``(n,)``."""
        q_arr = self._check_states(qs)
        truth = self._compiled.truth(states)
        if truth.shape[:-1] != q_arr.shape or q_arr.ndim != 1:
            raise ShapeError(f"{q_arr.shape} product states for states {truth.shape[:-1]}")
        tuples = self._tuple_array[q_arr]
        keys = np.zeros(q_arr.shape, dtype=np.int64)
        for i, c in enumerate(self.components):
            v = valuations(truth[:, self._proj[i]])
            keys += c.next_table[tuples[:, i], v] * self._strides[i]
        unique, inverse = np.unique(keys, return_inverse=True)
        ids = np.array([self._materialise(k) for k in unique.tolist()], dtype=np.int64)
        out = ids[inverse.reshape(-1)] if unique.size else keys
        terminal = np.array(self._terminal, dtype=bool)[q_arr]
        return np.where(terminal, q_arr, out)

    def successor_tables(self, q: int) -> dict[int, int]:
        """``dst -> truth table over the product's atoms`` of the edges out of ``q``.

        Materialises the successors; terminal states loop on ``true``. For rendering and
        small products: the tables have ``2**len(atoms)`` bits.
        """
        q = self._check_state(q)
        n = len(self.atoms)
        if n > _MAX_RENDER_ATOMS:
            raise AutomatonError(
                f"the product has {n} atoms; edges are listed up to {_MAX_RENDER_ATOMS}"
            )
        if self._terminal[q]:
            return {q: (1 << (1 << n)) - 1}
        u = np.arange(1 << n, dtype=np.int64)
        keys = np.zeros_like(u)
        for i, c in enumerate(self.components):
            v = np.zeros_like(u)
            for k, atom in enumerate(self._proj[i].tolist()):
                v |= ((u >> atom) & 1) << k
            keys += c.next_table[self._tuples[q][i], v] * self._strides[i]
        out: dict[int, int] = {}
        for key in np.unique(keys).tolist():
            mask = np.packbits(keys == key, bitorder="little")
            dst = self._materialise(key)
            out[dst] = out.get(dst, 0) | int.from_bytes(mask.tobytes(), "little")
        return out

    def to_dot(self) -> str:
        """Graphviz text of the product's states reached so far, guards over its atoms."""
        from skillbank.automata.serialize import product_to_dot  # noqa: PLC0415 (a cycle: that module imports this one)

        return product_to_dot(self)

    # -- robustness and reward ------------------------------------------------------------
    def D(self, q: int) -> DNFClauses:
        """``OR_{i relevant} D_i(q_i)``, clauses over the product's atoms, not re-simplified."""
        q = self._check_state(q)
        cached = self._clauses.get(q)
        if cached is not None:
            return cached
        clauses: list[tuple[tuple[int, bool], ...]] = []
        states = self._tuples[q]
        for i in self._relevant[q]:
            proj = self._proj[i].tolist()
            for clause in self.components[i].D(states[i]):
                clauses.append(tuple((proj[a], p) for a, p in clause))
        result = tuple(clauses)
        self._clauses[q] = result
        return result

    def d_robustness(self, qs: object, states: object, actionable_only: bool = True) -> FloatArray:
        """``rho(s, D(q))``: ``max`` over the relevant components of ``rho(s, D_i(q_i))``.

        With ``actionable_only`` clauses are gated by their non-actionable literals, as in
        :meth:`FSPA.d_robustness`; the gate is per clause, so the identity still holds.
        """
        q_arr = self._check_states(qs)
        rho = self._compiled.robustness(states)
        if rho.shape[:-1] != q_arr.shape:
            raise ShapeError(f"{q_arr.shape} product states for states {rho.shape[:-1]}")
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
        self, qs: object, next_states: object, mode: str = "indicator", step_penalty: float = 0.0
    ) -> FloatArray:
        """theory sec. 3 with the product's ``D``; for the indicator reward this is
        ``max_i r_i`` over the relevant components."""
        return rewards_from_robustness(self.d_robustness(qs, next_states), mode, step_penalty)

    def encode(self, qs: object) -> NDArray[np.float32]:
        """Concatenated one-hots of the component states: ``(n,) -> (n, sum n_states_i)``."""
        q_arr = np.atleast_1d(self._check_states(qs))
        tuples = self._tuple_array[q_arr]
        out = np.zeros((q_arr.shape[0], self.encoding_dim), dtype=np.float32)
        rows = np.arange(q_arr.shape[0])
        for i in range(len(self.components)):
            out[rows, self._offsets[i] + tuples[:, i]] = 1.0
        return out


def _check_components(components: tuple[FSPA, ...]) -> None:
    if not components:
        raise AutomatonError("a product needs at least one component automaton")
    for i, c in enumerate(components):
        if not isinstance(c, FSPA):
            raise AutomatonError(f"component {i} is a {type(c).__name__}, not an FSPA")
    first = components[0].signature
    for i, c in enumerate(components[1:], start=1):
        if c.signature != first:
            raise AutomatonError(
                f"component {i} ({c.formula_text!r}) is over a different state signature than "
                f"component 0 ({components[0].formula_text!r}); products need one signature"
            )


def _strides(sizes: list[int]) -> list[int]:
    strides, acc = [], 1
    for size in sizes:
        strides.append(acc)
        acc *= size
    if acc >= _MAX_KEY:
        raise AutomatonError(f"the product of the component sizes ({acc}) is too large")
    return strides


def _atom_groups(atom_sets: list[list[int]]) -> list[list[int]]:
    """Components linked (transitively) by shared atoms, by union-find."""
    parent = list(range(len(atom_sets)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    owner: dict[int, int] = {}
    for i, atoms in enumerate(atom_sets):
        for a in atoms:
            if a in owner:
                parent[find(i)] = find(owner[a])
            else:
                owner[a] = i
    groups: dict[int, list[int]] = {}
    for i in range(len(atom_sets)):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())
