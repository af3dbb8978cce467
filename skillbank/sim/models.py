"""What a world says about itself for exact evaluation: its exact model and its horizon.

A world with finitely many states (the grid world) publishes ``exact_model()``, the transition
model that exact success probabilities are computed on; every world has an episode length,
published as ``horizon`` or ``episode_steps`` (or its Gymnasium spec's time limit).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym


def world_horizon(env: gym.Env[Any, Any]) -> int:
    """The episode length of a made world (1000 when it publishes none)."""
    spec = env.spec
    steps = spec.max_episode_steps if spec is not None else None
    for name in ("horizon", "episode_steps"):
        value = getattr(env.unwrapped, name, None)
        if isinstance(value, int):
            return value
    return int(steps or 1000)


def world_model(world_id: str) -> tuple[Any, int]:
    """A world's exact model (None when it has none) and its episode horizon."""
    env = gym.make(world_id)
    try:
        model_fn = getattr(env.unwrapped, "exact_model", None)
        return (None if model_fn is None else model_fn()), world_horizon(env)
    finally:
        env.close()
