"""Product-automaton tracking for a downloaded policy, from the components' FSPA documents.

Each component is stepped by its transition table ``next[q][v]`` (``v`` the valuation of its
atoms: bit ``k`` for its ``k``-th atom), rebuilt from the edges' truth tables. The product's
status is decided by the one :class:`~skillbank.acceptance.Acceptance` the library uses
(:meth:`~skillbank.acceptance.Acceptance.status`, theory sec. 4): a component is *done* when
final, *failed* when trapped; the product is final when the acceptance formula holds with the
done components true, a trap when it fails even with every undecided component true. Terminal
product states are absorbing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.acceptance import Acceptance, Status
from skillbank.errors import ArtifactError, AutomatonError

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


class ProductTracker:
    """Steps the components of a product on batches of states and reports its status."""

    def __init__(self, components: Sequence[ComponentTable], acceptance: Any) -> None:
        """``acceptance`` is the package's JSON tree (:meth:`Acceptance.to_json`)."""
        try:
            self.acceptance = Acceptance.from_json(acceptance)
            self.acceptance.check(len(components))
        except AutomatonError as exc:
            raise ArtifactError(f"acceptance of the policy: {exc.message}") from None
        self.components = tuple(components)
        self._cache: dict[tuple[int, ...], Status] = {}

    def initial(self) -> tuple[int, ...]:
        """The components' initial states ``(q_1, .., q_k)``."""
        return tuple(c.initial for c in self.components)

    def status(self, states: Sequence[int]) -> Status:
        """Final, trap and relevant components of the product state ``(q_1, .., q_k)`` (cached)."""
        key = tuple(int(q) for q in states)
        found = self._cache.get(key)
        if found is None:
            final = sum(
                1 << i
                for i, (q, c) in enumerate(zip(key, self.components, strict=True))
                if q in c.final
            )
            trap = sum(
                1 << i
                for i, (q, c) in enumerate(zip(key, self.components, strict=True))
                if q == c.trap
            )
            found = self.acceptance.status(len(key), final, trap)
            self._cache[key] = found
        return found

    def accepting(self, states: Sequence[int]) -> bool:
        """Whether a trajectory ending here satisfies the composed formula."""
        flags = [int(q) in c.accepting for q, c in zip(states, self.components, strict=True)]
        return self.acceptance.evaluate(flags)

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
