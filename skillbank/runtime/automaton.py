"""Product-automaton tracking for a downloaded policy, from the components' FSPA documents.

Each component is stepped by its transition table ``next[q][v]`` (``v`` the valuation of its
atoms: bit ``k`` for its ``k``-th atom), rebuilt from the edges' truth tables. The product's
status follows theory sec. 4 and ``skillbank.automata.product``: a component is *done* when
final, *failed* when trapped; the product is final when the acceptance formula holds with the
done components true, a trap when it fails even with every undecided component true; a
component is relevant when undecided and some outcome of the other undecided components makes
the formula's value depend on it. Terminal product states are absorbing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError
from skillbank.relevance import relevant_components

IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class ComponentTable:
    """One component FSPA as a transition table over the valuations of its atoms."""

    atoms: tuple[str, ...]
    next: IntArray  # (n_states, 2 ** n_atoms)
    initial: int
    accepting: frozenset[int]
    final: frozenset[int]
    trap: int | None

    @staticmethod
    def from_fspa_json(doc: Any) -> ComponentTable:
        """Rebuild the table from an FSPA document; refuse non-deterministic or partial ones."""
        try:
            atoms = tuple(str(a["text"]) for a in doc["atoms"])
            n_states, initial = int(doc["n_states"]), int(doc["initial"])
            states = doc["states"]
            edges = doc["edges"]
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed FSPA document in policy: {exc}") from None
        size = 1 << len(atoms)
        table = np.full((n_states, size), -1, dtype=np.int64)
        for edge in edges:
            src, dst, bits = int(edge["src"]), int(edge["dst"]), int(str(edge["table"]), 16)
            if not (0 <= src < n_states and 0 <= dst < n_states):
                raise ArtifactError("FSPA document in policy: an edge names a missing state")
            for v in range(size):
                if (bits >> v) & 1:
                    if table[src, v] != -1:
                        raise ArtifactError("FSPA document in policy: guards overlap")
                    table[src, v] = dst
        if (table < 0).any():
            raise ArtifactError("FSPA document in policy: guards are not exhaustive")
        accepting = frozenset(int(s["id"]) for s in states if s["accepting"])
        final = frozenset(int(s["id"]) for s in states if s["final"])
        traps = [int(s["id"]) for s in states if s["trap"]]
        trap = traps[0] if traps else None
        return ComponentTable(atoms, table, initial, accepting, final, trap)


def evaluate_acceptance(tree: Any, values: Sequence[bool]) -> bool:
    """Value of an acceptance tree (an int, or ``["&" | "|", child, ...]``)."""
    if isinstance(tree, int):
        return bool(values[tree])
    op, *children = tree
    parts = (evaluate_acceptance(child, values) for child in children)
    return all(parts) if op == "&" else any(parts)


def format_acceptance(tree: Any, leaf: Callable[[int], str] = str) -> str:
    """Text of an acceptance tree, each component written by ``leaf`` (its index by default)."""
    if isinstance(tree, int):
        return leaf(tree)
    op, *children = tree
    return "(" + f" {op} ".join(format_acceptance(c, leaf) for c in children) + ")"


def check_acceptance(tree: Any, n: int) -> None:
    """Refuse a malformed acceptance tree, or one naming a component that does not exist."""
    if isinstance(tree, int) and not isinstance(tree, bool):
        if not 0 <= tree < n:
            raise ArtifactError(f"acceptance names component {tree}; the policy has {n}")
        return
    if not (isinstance(tree, list) and len(tree) >= 2 and tree[0] in ("&", "|")):
        raise ArtifactError(f"malformed acceptance tree in policy: {tree!r:.80}")
    for child in tree[1:]:
        check_acceptance(child, n)


@dataclass(frozen=True)
class ProductStatus:
    final: bool
    trap: bool
    relevant: tuple[int, ...]

    @property
    def terminal(self) -> bool:
        return self.final or self.trap


def product_status(tree: Any, done: Sequence[bool], failed: Sequence[bool]) -> ProductStatus:
    """Final / trap flags and relevant components from the components' outcomes."""
    n = len(done)
    undecided = [i for i in range(n) if not done[i] and not failed[i]]
    final = evaluate_acceptance(tree, done)
    trap = not evaluate_acceptance(tree, [done[i] or i in undecided for i in range(n)])
    if final or trap:
        return ProductStatus(final and not trap, trap, ())
    relevant = relevant_components(
        undecided,
        lambda mask: evaluate_acceptance(
            tree, [done[i] or bool((mask >> i) & 1) for i in range(n)]
        ),
    )
    return ProductStatus(False, False, relevant)


class ProductTracker:
    """Steps the components of a product on batches of states and reports its status."""

    def __init__(self, components: Sequence[ComponentTable], acceptance: Any) -> None:
        check_acceptance(acceptance, len(components))
        self.components = tuple(components)
        self.acceptance = acceptance
        self._cache: dict[tuple[int, ...], ProductStatus] = {}

    def initial(self) -> tuple[int, ...]:
        return tuple(c.initial for c in self.components)

    def status(self, states: Sequence[int]) -> ProductStatus:
        key = tuple(int(q) for q in states)
        found = self._cache.get(key)
        if found is None:
            done = [q in c.final for q, c in zip(key, self.components, strict=True)]
            failed = [q == c.trap for q, c in zip(key, self.components, strict=True)]
            found = product_status(self.acceptance, done, failed)
            self._cache[key] = found
        return found

    def accepting(self, states: Sequence[int]) -> bool:
        """Whether a trajectory ending here satisfies the composed formula."""
        flags = [int(q) in c.accepting for q, c in zip(states, self.components, strict=True)]
        return evaluate_acceptance(self.acceptance, flags)

    def step(self, qs: IntArray, truth: dict[str, NDArray[np.bool_]]) -> IntArray:
        """Component states ``(n, k)`` after reading states whose atom truths are given.

        Rows whose product state is terminal do not move.
        """
        out = qs.copy()
        live = np.array([not self.status(row).terminal for row in qs.tolist()], dtype=bool)
        for i, comp in enumerate(self.components):
            v = np.zeros(len(qs), dtype=np.int64)
            for k, atom in enumerate(comp.atoms):
                v |= truth[atom].astype(np.int64) << k
            out[:, i] = np.where(live, comp.next[qs[:, i], v], qs[:, i])
        return out

    def encode(self, qs: IntArray) -> NDArray[np.float32]:
        """Concatenated one-hots of the component states, as the networks read them."""
        sizes = [c.next.shape[0] for c in self.components]
        out = np.zeros((len(qs), sum(sizes)), dtype=np.float32)
        offset = 0
        for i, size in enumerate(sizes):
            out[np.arange(len(qs)), offset + qs[:, i]] = 1.0
            offset += size
        return out
