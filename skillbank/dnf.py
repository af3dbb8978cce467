"""Gated robustness of a DNF over atoms: the one definition the automata and the runtime share.

It needs numpy alone, so that a downloaded policy (``skillbank.runtime``) computes a shaped
critic's potential exactly as ``skillbank.automata`` does for training.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from skillbank.arrays import Float64Array

#: ``OR_i AND_j l_ij`` as clauses of ``(atom index, positive)`` literals.
Clauses = Sequence[Sequence[tuple[int, bool]]]


def gated_dnf_robustness(
    clauses: Clauses, rho: Float64Array, truth: NDArray[np.bool_], actionable: Sequence[bool]
) -> Float64Array:
    """``rho(s, D(q))`` over actionable literals, each clause gated by its other literals.

    A clause's non-actionable literals are decided by the environment, not by the agent: the
    clause counts (with the min over its actionable literals) only where they hold at ``s``,
    and a clause with no actionable literal is dropped. Dropping the non-actionable literals
    outright, the literal reading of theory sec. 3, turns ``hand_in_sight & !psi_h`` into
    ``!psi_h`` and rewards interrupt's agent on nearly every step for staying in place.
    """
    out = np.full(rho.shape[:-1], -np.inf)
    for clause in clauses:
        value = np.full(rho.shape[:-1], np.inf)
        gate = np.ones(rho.shape[:-1], dtype=bool)
        acts = 0
        for atom, positive in clause:
            if actionable[atom]:
                acts += 1
                value = np.minimum(value, rho[..., atom] if positive else -rho[..., atom])
            else:
                gate &= truth[..., atom] if positive else ~truth[..., atom]
        if acts:
            out = np.maximum(out, np.where(gate, value, -np.inf))
    return out
