"""The exact part of a validation: a greedy policy's success probability on a world's model.

On a world with an exact model (the grid world, a toy-text MDP) the policy's greedy action in
every (cell, product state) is tabulated and the probability that the product automaton
accepts within the world's horizon is computed on the augmented model, with no sampling
error: from the model's own start distribution (uniform over cells where it has none), an
episode ending where the model's end cells end it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.acceptance import Acceptance
from skillbank.automata import FSPA
from skillbank.automata.product import ProductFSPA, product
from skillbank.runtime import ComposedPolicy
from skillbank.sim.models import world_model
from skillbank.skills.exact import augment, success_probability
from skillbank.spec import StateSignature


def policy_product(manifest: dict[str, Any]) -> ProductFSPA:
    """The (eager) product automaton of a policy bundle's components, with the library (for
    a temporal policy, the one automaton of its spec)."""
    signature = StateSignature.from_dict(manifest["signature"])
    temporal = manifest.get("temporal")
    if temporal is not None:  # a temporal policy follows its spec's own automaton
        return product([FSPA.from_json(temporal["fspa"], signature=signature)], Acceptance.var(0))
    fspas = [FSPA.from_json(c["fspa"], signature=signature) for c in manifest["components"]]
    return product(fspas, Acceptance.from_json(manifest["acceptance"]))


def exact_success(policy: ComposedPolicy) -> float | None:
    """Exact success probability of a greedy policy on a world with a model (else None)."""
    if policy.policy_type != "greedy":
        return None
    manifest = policy.manifest
    model, horizon = world_model(manifest["world_id"])
    if model is None:
        return None
    prod = policy_product(manifest)
    aug = augment(model, prod)
    table = greedy_table(policy, prod, aug.cell_obs, aug.n_q)
    return min(1.0, max(0.0, success_probability(table, aug, horizon)))


def greedy_table(
    policy: ComposedPolicy, prod: ProductFSPA, cell_obs: NDArray[Any], n_q: int | None = None
) -> NDArray[np.int64]:
    """A greedy policy's action in every (cell, product state); terminal states get 0."""
    cells = np.asarray(cell_obs, dtype=np.float64)
    table = np.zeros((len(cells), prod.n_states if n_q is None else n_q), dtype=np.int64)
    for q in prod.non_terminal_states():
        tuples = np.tile(np.array(prod.component_states(q)), (len(cells), 1))
        table[:, q] = np.argmax(policy.q_values(cells, tuples), axis=1)
    return table
