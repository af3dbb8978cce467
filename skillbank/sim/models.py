"""What a world says about itself for exact evaluation: its exact model and its horizon.

A world with finitely many states (the grid world, a toy-text MDP) declares an exact model
(``[model]`` in its definition), the transition model that exact success probabilities are
computed on; every world has an episode length (``episode_steps``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from skillbank.worlds import WorldEnv, get_world


def world_horizon(env: gym.Env[Any, Any]) -> int:
    """The episode length of a made world (1000 when it publishes none)."""
    if isinstance(env.unwrapped, WorldEnv):
        return env.unwrapped.episode_steps
    spec = env.spec
    steps = spec.max_episode_steps if spec is not None else None
    for name in ("horizon", "episode_steps"):
        value = getattr(env.unwrapped, name, None)
        if isinstance(value, int):
            return value
    return int(steps or 1000)


def world_model(world_id: str) -> tuple[Any, int]:
    """A world's exact model (None when it declares none) and its episode horizon."""
    world = get_world(world_id)
    if not world.definition.model_source:
        return None, world.definition.episode_steps
    env = world.make()
    try:
        return env.exact_model(), env.episode_steps
    finally:
        env.close()
