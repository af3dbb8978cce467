"""The composed critic of a product FSPA (theory sec. 4, the thesis' Eq. 6.8 and 6.9).

For product state ``q = (q_1, .., q_n)`` and the components ``R(q)`` still relevant there,

    max:      Q(s, a, q) = max_{i in R(q)} Q_i(s, a, q_i)                  (the thesis' method)
    average:  Q(s, a, q) = 1/|R(q)| sum_{i in R(q)} Q_i(s, a, q_i)         (Haarnoja et al. 2018)
    soft:     Q(s, a, q) = alpha log sum_{i in R(q)} exp(Q_i(s, a, q_i) / alpha)

A terminal product state has no relevant component; its value is 0, as in the components.
Each component critic is evaluated once per batch, so the cost is linear in the components.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from skillbank.automata.product import ProductFSPA
from skillbank.errors import ConfigError, IncompatibleSkillsError, ShapeError
from skillbank.methods import check_method
from skillbank.runtime.combine import combine_values
from skillbank.skills.critics import Critic


class ComposedCritic:
    """``Q(s, a, q)`` of a product FSPA from its components' critics."""

    def __init__(
        self,
        critics: Sequence[Critic],
        product: ProductFSPA,
        method: str = "max",
        alpha: float = 1.0,
    ) -> None:
        check_method(method)
        if method == "soft" and not alpha > 0:
            raise ConfigError(f"soft composition needs alpha > 0, got {alpha}")
        if len(critics) != len(product.components):
            raise IncompatibleSkillsError(
                f"{len(critics)} critics for a product of {len(product.components)} automata"
            )
        kinds = {c.discrete for c in critics}
        if len(kinds) != 1:
            raise IncompatibleSkillsError("cannot compose discrete and continuous critics")
        self.critics = tuple(critics)
        self.product = product
        self.method = method
        self.alpha = float(alpha)
        self.discrete = kinds.pop()
        self._tuple_table = np.zeros((0, len(critics)), dtype=np.int64)
        self._relevant_table = np.zeros((0, len(critics)), dtype=bool)

    def components_of(self, qs: NDArray[Any]) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Component states ``(n, k)`` and relevance mask ``(n, k)`` of product states.

        Both are tabulated once per product state (a lazy product grows as it is stepped),
        so a batch costs one indexing, not a Python loop.
        """
        q_arr = np.asarray(qs, dtype=np.int64)
        known = len(self._relevant_table)
        if q_arr.size and int(q_arr.max()) >= known:
            self._grow(int(q_arr.max()) + 1)
        return self._tuple_table[q_arr], self._relevant_table[q_arr]

    def _grow(self, n_states: int) -> None:
        k = len(self.critics)
        start = len(self._relevant_table)
        tuples = np.zeros((n_states, k), dtype=np.int64)
        relevant = np.zeros((n_states, k), dtype=bool)
        tuples[:start], relevant[:start] = self._tuple_table, self._relevant_table
        for q in range(start, n_states):
            tuples[q] = self.product.component_states(q)
            relevant[q, list(self.product.relevant(q))] = True
        self._tuple_table, self._relevant_table = tuples, relevant

    def component_values(
        self, obs: NDArray[Any], qs: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Every component's ``Q_i(s, a, q_i)`` stacked on axis 0, and the relevance mask."""
        q_arr = np.asarray(qs)
        if q_arr.ndim != 1 or np.asarray(obs).shape[0] != q_arr.shape[0]:
            raise ShapeError(f"obs {np.asarray(obs).shape} and product states {q_arr.shape}")
        tuples, relevant = self.components_of(q_arr)
        values = np.stack(
            [c.q_values(obs, tuples[:, i], actions) for i, c in enumerate(self.critics)]
        )
        return values, relevant

    def q_values(
        self, obs: NDArray[Any], qs: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """Discrete: ``(n, n_actions)``; continuous: ``(n,)`` for the given actions."""
        values, relevant = self.component_values(obs, qs, actions)
        return combine_values(values, relevant.T, self.method, self.alpha)

    def greedy_actions(self, obs: NDArray[Any], qs: NDArray[Any]) -> NDArray[np.int64]:
        """``argmax_a Q(s, a, q)`` for discrete critics (the extracted policy)."""
        if not self.discrete:
            raise ConfigError("greedy extraction needs discrete critics; train an actor instead")
        return np.asarray(np.argmax(self.q_values(obs, qs), axis=1), dtype=np.int64)

    def torch_q(self, obs: torch.Tensor, qs: NDArray[Any], actions: torch.Tensor) -> torch.Tensor:
        """Composed ``Q`` differentiable in ``actions`` (continuous critics), shape ``(n,)``."""
        tuples, relevant = self.components_of(np.asarray(qs))
        values = []
        for i, critic in enumerate(self.critics):
            torch_q = getattr(critic, "torch_q", None)
            n_states = getattr(critic, "n_fspa_states", None)
            if torch_q is None or n_states is None:
                raise ConfigError(f"critic of kind {critic.kind!r} is not differentiable")
            one_hot = torch.zeros((obs.shape[0], int(n_states)), dtype=obs.dtype)
            one_hot[torch.arange(obs.shape[0]), torch.from_numpy(tuples[:, i])] = 1.0
            values.append(torch_q(torch.cat([obs, one_hot], dim=1), actions))
        stacked = torch.stack(values)
        mask = torch.from_numpy(relevant.T.copy())
        return combine_torch(stacked, mask, self.method, self.alpha)


def combine_torch(
    values: torch.Tensor, mask: torch.Tensor, method: str, alpha: float
) -> torch.Tensor:
    """:func:`skillbank.runtime.combine.combine_values` in torch, differentiable in ``values``."""
    any_relevant = mask.any(dim=0)
    neg_inf = torch.full_like(values, -torch.inf)
    if method == "max":
        out = torch.where(mask, values, neg_inf).max(dim=0).values
    elif method == "average":
        total = torch.where(mask, values, torch.zeros_like(values)).sum(dim=0)
        out = total / mask.sum(dim=0).clamp(min=1)
    else:
        out = alpha * torch.logsumexp(torch.where(mask, values / alpha, neg_inf), dim=0)
    return torch.where(any_relevant, out, torch.zeros_like(out))
