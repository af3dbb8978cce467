"""The training record's evaluation of a Stable-Baselines3 model.

Two measures: the success rate of deterministic rollouts on the plain augmented env (any
world), and, where the world has an exact model (the grid world, a toy-text MDP), the exact
success probability of the critic's greedy policy next to the optimal one (from the model's
own start distribution, with its end cells, :mod:`skillbank.skills.exact`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from skillbank.errors import WorldError
from skillbank.skills.critics import Critic
from skillbank.skills.exact import (
    augment,
    greedy_policy_of,
    optimal_success_probability,
    success_probability,
)


def evaluate(
    model: Any, env: gym.Env[Any, Any], episodes: int, seed: int
) -> tuple[float, float, list[bool]]:
    """Deterministic episodes on the plain augmented env: (success rate, mean return, outcomes)."""
    outcomes: list[bool] = []
    returns: list[float] = []
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            done = terminated or truncated
        outcomes.append(bool(info["satisfied"]))
        returns.append(total)
    return float(np.mean(outcomes)), float(np.mean(returns)), outcomes


def exact_success(
    env: gym.Env[Any, Any], automaton: Any, critic: Critic, horizon: int
) -> dict[str, float] | None:
    """Exact success of the greedy policy of a discrete critic, where the world has a model."""
    exact_model = getattr(env.unwrapped, "exact_model", None)
    if exact_model is None or not critic.discrete:
        return None
    try:
        model = exact_model()
    except WorldError:  # a world of the world layer that declares no model
        return None
    aug = augment(model, automaton)
    policy = greedy_policy_of(critic, aug.cell_obs, aug.n_q)
    return {
        "exact_success_probability": success_probability(policy, aug, horizon),
        "optimal_success_probability": optimal_success_probability(aug, horizon),
    }
