"""The per-state choice of a temporal composition, as a downloaded policy runs it.

A temporal policy follows its spec's own automaton (one table, like a product of one). Each
state ``q`` names *terms*; a term is the ``min`` of the critics it serves with (component
``i`` read at component state ``q_i``), times its plan ``weight``, less ``avoid_weight``
times the ``max`` of the critics of the predicates it must stay away from:

    value(s, a, q) = max_terms [ weight * min_{(i, q_i) in serve} Q_i(s, q_i, a)
                                 - avoid_weight * max_{(j, q_j) in avoid} Q_j(s, q_j, a) ]

An exact state has one term of weight 1 (the stored critic of its residual task); an option
state one per guard it may pursue, weighted by how close the guard's target is to acceptance.
The weights scale values under the library's reward conventions (rewards of at least 0:
indicator rewards and terminal bonuses). A terminal or unserved state is worth 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError
from skillbank.runtime.automaton import ComponentTable

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
#: ``(component, rows, component states) -> values`` for those rows.
ComponentValues = Callable[[int, IntArray, IntArray], FloatArray]


@dataclass(frozen=True)
class RuntimeTerm:
    """One term of a state (see the module docstring)."""

    serve: tuple[tuple[int, int], ...]
    weight: float
    avoid: tuple[tuple[int, int], ...]
    avoid_weight: float


def _pairs(raw: Any, k: int) -> tuple[tuple[int, int], ...]:
    out = []
    for pair in raw:
        i, q = int(pair[0]), int(pair[1])
        if not 0 <= i < k or q < 0:
            raise ArtifactError(f"temporal policy: a term names component {i} of {k}")
        out.append((i, q))
    return tuple(out)


class TemporalChoice:
    """The terms of every spec state, over ``k`` components."""

    def __init__(self, doc: Any, k: int) -> None:
        try:
            self.table = ComponentTable.from_fspa_json(doc["fspa"])
            states = list(doc["states"])
            n = self.table.next.shape[0]
            self.kinds = ["unserved"] * n
            self.terms: list[tuple[RuntimeTerm, ...]] = [()] * n
            for entry in states:
                q = int(entry["state"])
                if not 0 <= q < n:
                    raise ArtifactError(f"temporal policy: no spec state {q}")
                self.kinds[q] = str(entry["kind"])
                self.terms[q] = tuple(
                    RuntimeTerm(
                        _pairs(t["serve"], k),
                        float(t["weight"]),
                        _pairs(t.get("avoid", ()), k),
                        float(t.get("avoid_weight", 0.0)),
                    )
                    for t in entry["terms"]
                )
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed temporal policy: {exc}") from None
        # the state each component is read at, per spec state (-1: not read there)
        self.uses = np.full((n, k), -1, dtype=np.int64)
        self.serves = np.zeros((n, k), dtype=bool)
        for q, terms in enumerate(self.terms):
            for term in terms:
                for (i, state), serving in [(p, True) for p in term.serve] + [
                    (p, False) for p in term.avoid
                ]:
                    if self.uses[q, i] not in (-1, state):
                        raise ArtifactError(
                            f"temporal policy: component {i} read at two states in state {q}"
                        )
                    self.uses[q, i] = state
                    self.serves[q, i] |= serving

    def component_states(self, qs: IntArray) -> IntArray:
        """``(n, k)``: each component's state at the spec states ``qs (n,)`` (0 where it is
        not read: the caller masks those rows out)."""
        return np.maximum(self.uses[qs], 0)

    def relevant(self, qs: IntArray) -> NDArray[np.bool_]:
        """``(k, n)``: the components whose actors propose at spec states ``qs``."""
        return self.serves[qs].T

    def values(
        self, component: ComponentValues, qs: IntArray, shape: tuple[int, ...]
    ) -> FloatArray:
        """The composed value of every row (``shape``: ``(n,)`` or ``(n, n_actions)``)."""
        out = np.zeros(shape, dtype=np.float64)
        read: dict[int, FloatArray] = {}
        for i in range(self.uses.shape[1]):
            rows = np.flatnonzero(self.uses[qs, i] >= 0)
            if len(rows):
                full = np.zeros(shape, dtype=np.float64)
                full[rows] = component(i, rows, self.uses[qs[rows], i])
                read[i] = full
        for q in np.unique(qs).tolist():
            rows = np.flatnonzero(qs == q)
            best = None
            for term in self.terms[q]:
                value = np.zeros((len(rows), *shape[1:]))
                if term.serve:
                    served = np.min(np.stack([read[i][rows] for i, _ in term.serve]), axis=0)
                    value = term.weight * served
                if term.avoid:
                    near = np.max(np.stack([read[j][rows] for j, _ in term.avoid]), axis=0)
                    value = value - term.avoid_weight * near
                best = value if best is None else np.maximum(best, value)
            if best is not None:
                out[rows] = best
        return out
