"""Exact composition on a world with a known model (the grid world, a toy-text MDP).

Value iteration on the product MDP gives the optimal policy of the composed task; the composed
greedy policy is evaluated exactly on the same model. The difference is the composition's
optimality gap, which theory sec. 4 says may be non-zero (``max_i Q*_i`` is in general only
a lower bound of ``Q*`` of the product).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank import budget
from skillbank.compose.critic import ComposedCritic
from skillbank.skills.exact import (
    AugmentedModel,
    GridModelLike,
    ValueIterationResult,
    augment,
    greedy_policy,
    greedy_policy_of,
    start_distribution,
    success_probabilities,
    value_iteration,
)


@dataclass(frozen=True)
class ExactReport:
    """Exact figures of a policy against the optimum of the same augmented MDP.

    ``success`` / ``optimal_success``: probability of acceptance within ``horizon`` steps from
    the model's initial distribution (uniformly random cells where it has none). ``value`` /
    ``optimal_value``: expected discounted return ``E[V(s_0, q_0)]`` under the product reward.
    ``gap = optimal - policy`` for each.
    ``success_short`` / ``optimal_success_short``: the same within ``short_horizon`` steps,
    where speed shows (within the world's long horizon nearly every policy succeeds).
    """

    horizon: int
    discount: float
    success: float
    optimal_success: float
    value: float
    optimal_value: float
    short_horizon: int = 20
    success_short: float = 0.0
    optimal_success_short: float = 0.0

    @property
    def success_gap(self) -> float:
        """``optimal_success - success``."""
        return self.optimal_success - self.success

    @property
    def value_gap(self) -> float:
        """``optimal_value - value``."""
        return self.optimal_value - self.value

    def to_dict(self) -> dict[str, float]:
        """The fields and both gaps as a flat dict of numbers."""
        out: dict[str, float] = dict(asdict(self))
        out["success_gap"] = self.success_gap
        out["value_gap"] = self.value_gap
        return out


def policy_values(
    aug: AugmentedModel, policy: NDArray[Any], discount: float, tol: float = 1e-10
) -> NDArray[np.float64]:
    """``V^pi(s, q)`` of a deterministic policy by iterating the Bellman expectation operator."""
    under = aug.successors.under(np.asarray(policy, dtype=np.int64))
    values = np.zeros((aug.n_cells, aug.n_q))
    live = ~aug.terminal[None, :]
    for _ in range(100_000):
        budget.check_time()
        new = under.expect(aug.continuation(values, discount)) * live
        if float(np.abs(new - values).max()) < tol:
            return np.asarray(new, dtype=np.float64)
        values = new
    return values


def start_value(aug: AugmentedModel, values: NDArray[Any]) -> float:
    """``E[V(s_0, q_0)]`` for ``s_0`` from the model's initial distribution (uniform over cells
    where it has none) and ``q_0 = step(q_init, s_0)``."""
    q0 = aug.initial_q
    start = np.where(aug.terminal[q0], 0.0, values[np.arange(aug.n_cells), q0])
    if aug.initial is None:
        return float(start.mean())
    return float(start_distribution(aug) @ start)


def _probability(p: float) -> float:
    """Clip the last bits of rounding that dynamic programming leaves above 1 or below 0."""
    return min(1.0, max(0.0, p))


def exact_report(
    policy: NDArray[Any],
    aug: AugmentedModel,
    discount: float,
    horizon: int,
    short_horizon: int = 20,
    optimum: ValueIterationResult | None = None,
) -> ExactReport:
    """Exact success probability and value of ``policy[s, q]`` next to the optimal ones
    (``optimum``: the product's value iteration, when the caller has it already)."""
    optimum = optimum or value_iteration(aug, discount)
    short = min(short_horizon, horizon)
    success, success_short = success_probabilities(policy, aug, (horizon, short))
    optimal, optimal_short = success_probabilities(None, aug, (horizon, short))
    return ExactReport(
        horizon=horizon,
        discount=discount,
        success=_probability(success),
        optimal_success=_probability(optimal),
        value=start_value(aug, policy_values(aug, policy, discount)),
        optimal_value=start_value(aug, optimum.values()),
        short_horizon=short,
        success_short=_probability(success_short),
        optimal_success_short=_probability(optimal_short),
    )


def exact_composition(
    model: GridModelLike, critic: ComposedCritic, discount: float, horizon: int
) -> tuple[ExactReport, NDArray[np.int64], NDArray[np.int64]]:
    """Report of the composed greedy policy on the product MDP, with both policy tables.

    Returns the report, the composed policy ``pi[s, q]`` and the optimal one of the product.
    """
    aug = augment(model, critic.product)
    composed = greedy_policy_of(critic, aug.cell_obs, aug.n_q)
    optimum = value_iteration(aug, discount)
    optimal = greedy_policy(optimum.q_table)
    return exact_report(composed, aug, discount, horizon, optimum=optimum), composed, optimal
