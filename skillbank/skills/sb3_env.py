"""The augmented environment a Stable-Baselines3 learner trains and is evaluated on.

The world is made through the world layer with the config's episode length, wrapped
in :class:`skillbank.sim.FSPAEnv` with the config's reward, and, for training only, with the
config's training aids (reverse curriculum, random automaton resets, shaping, penalties) and
SB3's ``Monitor`` for the episode returns.
"""

from __future__ import annotations

import logging
from typing import Any

import gymnasium as gym

from skillbank.sim import get_world
from skillbank.sim.fspa_env import FSPAEnv
from skillbank.sim.starts import ReverseCurriculum
from skillbank.skills.config import DeepConfig

logger = logging.getLogger(__name__)


def make_env(
    world_id: str, automaton: Any, config: DeepConfig, training: bool = True
) -> gym.Env[Any, Any]:
    """The augmented env; the curriculum and random automaton resets only when ``training``."""
    # SB3 loads when training starts
    from stable_baselines3.common.monitor import Monitor  # noqa: PLC0415

    world = get_world(world_id).make(config.horizon)
    curriculum = None
    radii = world.definition.training.curriculum_radii
    if training and config.curriculum and (radii is None or not world.curriculum_capable):
        logger.warning(
            "world %s declares no %s: the reverse curriculum is off",
            world.world_id,
            "curriculum radii" if radii is None else "reset to chosen states",
        )
    elif training and config.curriculum and radii is not None:
        r0, r1 = radii
        episodes = max(1, int(config.budget * config.curriculum_fraction / config.horizon))
        curriculum = ReverseCurriculum(r0, r1, episodes, config.curriculum_probability)
    env = FSPAEnv(
        world,
        automaton,
        reward_mode=config.reward_mode,  # type: ignore[arg-type]
        step_penalty=config.step_penalty if training else 0.0,
        terminal_bonus=config.terminal_bonus if training else 0.0,
        trap_penalty=config.trap_penalty if training else 0.0,
        random_automaton_reset=training and config.random_automaton_reset,
        curriculum=curriculum,
        shaping=config.potential() if training else None,
        discount=config.discount,
    )
    return Monitor(env) if training else env
