"""Benchmark aid: SAC trained by SBX (Stable-Baselines3 in JAX), kept as skillbank's networks.

Not a trainer of the package (``pip install sbx-rl`` for the benchmarks): measured beside SB3 on
the plates (``bench/train_speed.py``), SBX brought less than the 1.5x that would make it worth
an optional dependency (see the README's training section). It trains the same SAC, on the
same augmented env (:func:`skillbank.skills.sb3_env.make_env`) with the same counterfactual and
hindsight buffer (SBX runs SB3's off-policy loop and buffers), the config's networks, batch and
gradient steps; its update is one compiled JAX function, which is what makes it faster on a
CPU. After training the weights are copied out of SBX's parameter trees into
:class:`TwinQCritic` and :class:`GaussianActor`, so the skill is the one an SB3 run stores (the
same safetensors critic and actor, the same replay arrays).

SBX's networks: the critics are one ``VmapContinuousCritic_0`` tree whose ``Dense_i`` kernels
stack the critics on axis 0, ``(n_critics, in, out)``; the actor is ``Dense_0 .. Dense_{L-1}``
(the latent ReLU layers), ``Dense_L`` (the mean) and ``Dense_{L+1}`` (the log standard
deviation). Flax kernels are ``(in, out)``, torch's ``Linear`` weights ``(out, in)``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from skillbank.errors import ConfigError
from skillbank.skills.actors import Actor, GaussianActor
from skillbank.skills.config import SACConfig
from skillbank.skills.critics import Critic, TwinQCritic
from skillbank.skills.nets import linear_layers
from skillbank.skills.record import Replay
from skillbank.skills.sb3_model import replay_buffer_options


def sbx_available() -> bool:
    """Whether SBX (and JAX) can be imported."""
    import importlib.util

    return importlib.util.find_spec("sbx") is not None


def build_sbx_model(config: SACConfig, env: gym.Env[Any, Any]) -> Any:
    """SBX's SAC for ``config`` on ``env``: what :func:`build_model` builds with SB3."""
    if not isinstance(config, SACConfig):
        raise ConfigError(f"the SBX trainer trains SAC, not {config.algorithm}")
    if not sbx_available():
        raise ConfigError("the SBX trainer needs SBX: pip install sbx-rl")
    import sbx

    kwargs = replay_buffer_options(config, env)  # the same buffer as an SB3 run
    return sbx.SAC(
        "MlpPolicy",
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        gamma=config.discount,
        tau=config.tau,
        ent_coef=config.ent_coef,
        train_freq=config.train_freq,
        gradient_steps=config.gradient_steps,
        policy_kwargs={"net_arch": list(config.net_arch)},
        seed=config.seed,
        verbose=0,
        **kwargs,
    )


def _dense(params: Any, name: str, index: Any = ()) -> tuple[np.ndarray[Any, Any], ...]:
    layer = params[name]
    kernel = np.array(layer["kernel"], dtype=np.float32)[index]
    bias = np.array(layer["bias"], dtype=np.float32)[index]
    return kernel, bias


def _load(seq: torch.nn.Module, layers: list[tuple[np.ndarray[Any, Any], ...]]) -> None:
    linears = linear_layers(seq)  # type: ignore[arg-type]
    if len(linears) != len(layers):
        raise ConfigError(f"SBX network has {len(layers)} layers, skillbank's {len(linears)}")
    with torch.no_grad():
        for linear, (kernel, bias) in zip(linears, layers, strict=True):
            if tuple(linear.weight.shape) != kernel.T.shape:
                raise ConfigError(f"SBX layer {kernel.shape} does not fit {linear.weight.shape}")
            linear.weight.copy_(torch.from_numpy(np.ascontiguousarray(kernel.T)))
            linear.bias.copy_(torch.from_numpy(np.ascontiguousarray(bias)))


def _obs_dim(model: Any, n_fspa_states: int) -> int:
    return int(model.observation_space.shape[0]) - n_fspa_states


def critic_from_sbx(model: Any, n_fspa_states: int, hidden: list[int]) -> TwinQCritic:
    """SBX SAC's critics as a :class:`TwinQCritic` (weights copied)."""
    params = model.policy.qf_state.params["params"]["VmapContinuousCritic_0"]
    n_critics = int(np.asarray(params["Dense_0"]["kernel"]).shape[0])
    space = model.action_space
    twin = TwinQCritic(
        _obs_dim(model, n_fspa_states),
        n_fspa_states,
        int(space.shape[0]),
        hidden,
        space.low,
        space.high,
        n_critics,
    )
    for k, net in enumerate(twin.nets):
        _load(net, [_dense(params, f"Dense_{i}", k) for i in range(len(hidden) + 1)])
    return twin


def actor_from_sbx(model: Any, n_fspa_states: int, hidden: list[int]) -> GaussianActor:
    """SBX SAC's squashed Gaussian actor as a :class:`GaussianActor` (weights copied)."""
    params = model.policy.actor_state.params["params"]
    space = model.action_space
    gauss = GaussianActor(
        _obs_dim(model, n_fspa_states),
        n_fspa_states,
        int(space.shape[0]),
        hidden,
        space.low,
        space.high,
    )
    n = len(hidden)
    _load(gauss.latent, [_dense(params, f"Dense_{i}") for i in range(n)])
    _load(gauss.mu, [_dense(params, f"Dense_{n}")])
    _load(gauss.log_std, [_dense(params, f"Dense_{n + 1}")])
    return gauss


def sbx_parts(
    model: Any, automaton: Any, config: SACConfig, replay_keep: int | None = None
) -> tuple[Critic, Actor, Replay]:
    """What a skill keeps of an SBX model: :func:`skillbank.skills.sb3_parts.sb3_parts`'s
    critic (corrected back when shaped), actor and replay, read off SBX's parameters."""
    from skillbank.skills.sb3_parts import replay_from_sb3
    from skillbank.skills.shaped import shaped_critic, task_rewards

    n_q = int(automaton.encoding_dim)
    keep = config.replay_keep if replay_keep is None else replay_keep
    hidden = list(config.net_arch)
    critic = shaped_critic(critic_from_sbx(model, n_q, hidden), automaton, config)
    replay = task_rewards(replay_from_sb3(model, n_q, keep), automaton, config)
    return critic, actor_from_sbx(model, n_q, hidden), replay
