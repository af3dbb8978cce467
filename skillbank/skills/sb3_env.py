"""The augmented environment a Stable-Baselines3 learner trains and is evaluated on.

The world is made through the world layer with the config's episode length, wrapped
in :class:`skillbank.sim.FSPAEnv` with the config's reward, and, for training only, with the
config's training aids (reverse curriculum, random automaton resets, shaping, penalties) and
SB3's ``Monitor`` for the episode returns, every episode reset with its own seed
(:class:`EpisodeSeeds`: what lets a checkpointed training resume exactly).
"""

from __future__ import annotations

import logging
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np

from skillbank.sim import get_world
from skillbank.sim.fspa_env import FSPAEnv
from skillbank.sim.starts import ReverseCurriculum
from skillbank.skills.config import DeepConfig

logger = logging.getLogger(__name__)

W = TypeVar("W")


def wrapper_of(env: Any, cls: type[W]) -> W | None:
    """The first ``cls`` in ``env``'s chain of wrappers (``env`` itself included; an SB3
    vector env is read through its first env), or None."""
    inner: Any = env.envs[0] if hasattr(env, "envs") else env
    while not isinstance(inner, cls):
        if not hasattr(inner, "env"):
            return None
        inner = inner.env
    return inner


class EpisodeSeeds(gym.Wrapper[Any, Any, Any, Any]):
    """Reset episode ``k`` of a training with a reset seed drawn from ``(base, k)``.

    A seed given to ``reset`` becomes the base (SB3 gives the run's seed at the first reset)
    without restarting the count, so a resumed run that set :attr:`episode` goes on with the
    seed of the episode it stopped before. The wrapped env's curriculum count, when it has
    one, is set to the episode number before each reset (it counts resets, as this does).
    """

    def __init__(self, env: gym.Env[Any, Any], base: int) -> None:
        super().__init__(env)
        self.base = int(base)
        #: the number of the next episode
        self.episode = 0

    def seed_of(self, episode: int) -> int:
        """The reset seed of episode ``episode``."""
        return int(np.random.SeedSequence([self.base, episode]).generate_state(1)[0])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset with the next episode's seed (``seed``, if given, becomes the base)."""
        if seed is not None:
            self.base = int(seed)
        try:
            set_episode = self.env.get_wrapper_attr("set_curriculum_episode")
        except AttributeError:
            set_episode = None
        if callable(set_episode):
            set_episode(self.episode)
        k = self.episode
        self.episode += 1
        return self.env.reset(seed=self.seed_of(k), options=options)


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
    return Monitor(EpisodeSeeds(env, config.seed)) if training else env
