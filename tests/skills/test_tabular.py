"""Tabular Q-learning on the augmented grid MDP reaches the exact optimum (seed sec 6.6.1)."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from skills_cases import PHI_2, grid_augmented

from skillbank.skills.config import TabularQConfig
from skillbank.skills.exact import (
    greedy_policy,
    optimal_success_probability,
    state_visitation,
    success_probability,
    value_iteration,
)
from skillbank.skills.record import TrainingProgress
from skillbank.skills.tabular import TabularOutcome, q_learning


@cache
def _learned(spec: str) -> TabularOutcome:
    return q_learning(grid_augmented(spec), TabularQConfig(seed=3), 8, 10)


@pytest.mark.parametrize("horizon", [200, 20])
def test_greedy_policy_is_near_optimal(seed_spec: str, horizon: int) -> None:
    """The thesis' target (horizon 200) and a short horizon where success is not a given."""
    aug = grid_augmented(seed_spec)
    policy = greedy_policy(_learned(seed_spec).critic.table)
    optimum = optimal_success_probability(aug, horizon)
    assert success_probability(policy, aug, horizon) >= optimum - 0.01


def test_q_values_match_value_iteration_where_the_policy_goes(seed_spec: str) -> None:
    aug = grid_augmented(seed_spec)
    learned = _learned(seed_spec).critic.table.astype(np.float64)
    exact = value_iteration(aug, 0.95).q_table
    visited = state_visitation(greedy_policy(learned), aug, 200) > 1e-6
    error = np.abs(learned - exact)[visited]  # every action of each visited (cell, q)
    assert error.max() < 0.06
    assert error.mean() < 0.02


def test_record_and_replay_describe_the_run(seed_spec: str) -> None:
    out = _learned(seed_spec)
    record = out.record
    assert record.algorithm == "tabular_q"
    assert record.budget > 3_000_000
    assert record.eval_success_rate >= 0.95
    assert record.metrics["exact_success_probability"] >= 0.99
    assert len(record.return_curve) > 10
    replay = out.replay
    aug = grid_augmented(seed_spec)
    cells = replay.obs[:, 1].astype(int) * 8 + replay.obs[:, 0].astype(int)
    nxt = replay.next_obs[:, 1].astype(int) * 8 + replay.next_obs[:, 0].astype(int)
    # Every stored transition is one the model allows, with the automaton's own step and reward.
    assert np.all(aug.P[cells, replay.actions, nxt] > 0)
    np.testing.assert_array_equal(replay.fspa_next_q, aug.next_q[replay.fspa_q, nxt])
    np.testing.assert_array_equal(replay.rewards, aug.reward[replay.fspa_q, nxt])
    np.testing.assert_array_equal(replay.terminated, aug.terminal[replay.fspa_next_q])


def test_too_few_updates_do_not_converge_and_progress_is_reported() -> None:
    """The checks above can fail: a starved run misses the exact Q-values."""
    aug = grid_augmented(PHI_2)
    reports: list[TrainingProgress] = []
    out = q_learning(aug, TabularQConfig(n_updates=20_000, n_envs=64), 8, 10, reports.append)
    exact = value_iteration(aug, 0.95).q_table
    assert np.abs(out.critic.table - exact).max() > 0.1
    assert reports and reports[-1].step == reports[-1].total
