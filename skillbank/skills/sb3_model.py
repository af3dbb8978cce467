"""The Stable-Baselines3 algorithm object for a typed config (DQN, SAC, TD3, DDPG).

Every model is an MLP policy on the CPU, seeded from the config. Counterfactual and hindsight
experience are wired in by name, as SB3 does (``replay_buffer_class``):
:class:`skillbank.skills.sb3_buffer.CounterfactualReplayBuffer`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from skillbank.errors import ConfigError
from skillbank.skills.config import DeepConfig, DQNConfig, SACConfig, TD3Config


def replay_buffer_options(config: DeepConfig, env: gym.Env[Any, Any]) -> dict[str, Any]:
    """The replay buffer arguments of an SB3-style algorithm for ``config``: the
    counterfactual/hindsight buffer over ``env``'s automaton when either is on, else none."""
    if not (config.counterfactual or config.hindsight):
        return {}
    # SB3 is imported by the buffer's module: it loads when training starts
    from skillbank.skills.sb3_buffer import CounterfactualReplayBuffer, fspa_env_of  # noqa: PLC0415

    return {
        "replay_buffer_class": CounterfactualReplayBuffer,
        "replay_buffer_kwargs": {
            "fspa_env": fspa_env_of(env),
            "counterfactual": config.counterfactual,
            "hindsight": config.hindsight,
            "seed": config.seed,
        },
    }


def build_model(config: DeepConfig, env: gym.Env[Any, Any]) -> Any:
    """The SB3 algorithm object for ``config`` (CPU, MLP policy, seeded)."""
    # SB3 loads when training starts
    import stable_baselines3 as sb3  # noqa: PLC0415
    from stable_baselines3.common.noise import NormalActionNoise  # noqa: PLC0415

    common: dict[str, Any] = {
        "learning_rate": config.learning_rate,
        "buffer_size": config.buffer_size,
        "learning_starts": config.learning_starts,
        "batch_size": config.batch_size,
        "gamma": config.discount,
        "train_freq": config.train_freq,
        "gradient_steps": config.gradient_steps,
        "policy_kwargs": {"net_arch": list(config.net_arch)},
        "seed": config.seed,
        "device": "cpu",
        "verbose": 0,
    }
    common.update(replay_buffer_options(config, env))
    space = env.action_space
    discrete = isinstance(space, gym.spaces.Discrete)
    if isinstance(config, DQNConfig) != discrete:
        kind = "discrete (Discrete)" if isinstance(config, DQNConfig) else "continuous (Box)"
        raise ConfigError(f"{config.algorithm} needs a {kind} action space, got {space}")
    if isinstance(config, DQNConfig):
        return sb3.DQN(
            "MlpPolicy",
            env,
            exploration_fraction=config.exploration_fraction,
            exploration_final_eps=config.exploration_final_eps,
            target_update_interval=config.target_update_interval,
            **common,
        )
    if isinstance(config, SACConfig):
        if config.update in ("lean", "lean_bf16"):
            # the lean update subclasses SB3's SAC: it loads with SB3
            from skillbank.skills.sb3_sac import LeanSAC  # noqa: PLC0415

            bf16 = config.update == "lean_bf16"
            return LeanSAC(
                "MlpPolicy", env, tau=config.tau, ent_coef=config.ent_coef, bf16=bf16, **common
            )
        return sb3.SAC("MlpPolicy", env, tau=config.tau, ent_coef=config.ent_coef, **common)
    if not isinstance(space, gym.spaces.Box):
        raise ConfigError(f"{config.algorithm} needs a Box action space, got {space}")
    sigma = config.action_noise_std * (space.high - space.low) / 2.0
    noise = NormalActionNoise(np.zeros(space.shape), sigma)
    cls = sb3.TD3 if isinstance(config, TD3Config) else sb3.DDPG
    return cls("MlpPolicy", env, tau=config.tau, action_noise=noise, **common)
