"""The shaping potential of a shaped skill's critic, for the downloaded runtime.

A skill trained with potential-based shaping stores the critic of the shaped reward; its task
critic is ``Q = Q_shaped + Phi(s, q)`` with

    Phi(s, q) = offset(q) + distance_weight * clip(rho(s, D(q)), -clip, 0)

and ``Phi = 0`` on the states whose ``offset`` is ``null`` (terminal ones and those that cannot
reach acceptance). The bundle carries ``Phi`` tabulated per automaton state: ``offsets``
(``-hop_weight * hops(q)``), ``clauses`` (``D(q)`` as lists of ``[atom, positive]``) and which
atoms are ``actionable``; ``rho(s, D(q))`` is the gated robustness of ``skillbank.automata``
(a clause counts where its non-actionable literals hold, with the min over its actionable ones).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.arrays import Float64Array as FloatArray
from skillbank.dnf import gated_dnf_robustness
from skillbank.errors import ArtifactError
from skillbank.runtime.predicates import evaluate_robustness, evaluate_truth


class TabulatedPotential:
    """``Phi(s, q)`` from its tabulated document (see the module docstring)."""

    def __init__(self, doc: Mapping[str, Any], atom_trees: Mapping[str, Any]) -> None:
        try:
            self.distance_weight = float(doc["distance_weight"])
            self.clip = float(doc["clip"])
            self.offsets = [None if o is None else float(o) for o in doc["offsets"]]
            named = [
                [[(str(atom), bool(positive)) for atom, positive in clause] for clause in d]
                for d in doc["clauses"]
            ]
            actionable = {str(a): bool(v) for a, v in dict(doc["actionable"]).items()}
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(f"malformed shaping potential in policy: {exc}") from None
        if len(named) != len(self.offsets):
            raise ArtifactError("shaping potential: offsets and clauses differ in length")
        atoms = sorted({atom for d in named for clause in d for atom, _ in clause})
        missing = [a for a in atoms if a not in atom_trees or a not in actionable]
        if missing:
            raise ArtifactError(f"shaping potential names unknown atoms {missing}")
        index = {atom: k for k, atom in enumerate(atoms)}
        self.clauses = [[[(index[a], p) for a, p in clause] for clause in d] for d in named]
        self.actionable = [actionable[a] for a in atoms]
        self.trees = [atom_trees[a] for a in atoms]

    def __call__(self, qs: NDArray[np.int64], states: FloatArray) -> FloatArray:
        """``Phi(s, q) = offset(q) + distance_weight * clip(rho(s, D(q)), -clip, 0)`` per row.

        ``qs (n,)`` and ``states (n, dim)`` give ``(n,)``; 0 where ``offset(q)`` is null.
        """
        q_arr = np.asarray(qs, dtype=np.int64)
        out = np.zeros(len(q_arr))
        if len(q_arr) and (q_arr.min() < 0 or q_arr.max() >= len(self.offsets)):
            raise ArtifactError("shaping potential: automaton state out of range")
        shape = (len(states), len(self.trees))
        rho, truth = np.zeros(shape), np.zeros(shape, dtype=bool)
        for k, tree in enumerate(self.trees):
            rho[:, k], truth[:, k] = evaluate_robustness(tree, states), evaluate_truth(tree, states)
        for q in np.unique(q_arr).tolist():
            offset = self.offsets[q]
            if offset is None:
                continue
            mask = q_arr == q
            best = gated_dnf_robustness(self.clauses[q], rho[mask], truth[mask], self.actionable)
            clipped = np.clip(np.nan_to_num(best, nan=-self.clip, neginf=-self.clip), -self.clip, 0)
            out[mask] = offset + self.distance_weight * clipped
        return out
