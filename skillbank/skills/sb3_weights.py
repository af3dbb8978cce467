"""Copy the weights of a Stable-Baselines3 model into skillbank's plain-torch critics and actors.

SB3 is the trainer, not the storage format. Its MLP policies (``FlattenExtractor`` features,
``Linear``/``ReLU`` stacks) are read layer by layer:

* DQN: ``policy.q_net.q_net`` -> :class:`MLPQCritic`;
* SAC/TD3/DDPG: ``policy.critic.q_networks`` (``qf0``, ``qf1``; DDPG has one) ->
  :class:`TwinQCritic`;
* SAC actor: ``latent_pi``, ``mu``, ``log_std`` -> :class:`GaussianActor`;
  TD3/DDPG actor: ``mu`` (ending in ``Tanh``) -> :class:`DeterministicActor`.

The SB3 observation is ``world obs ++ one_hot(q)`` (what FSPAEnv emits), so the caller says how
many of its trailing entries are the automaton's encoding.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from torch import nn

from skillbank.errors import ConfigError
from skillbank.skills.actors import Actor, DeterministicActor, GaussianActor
from skillbank.skills.critics import Critic, MLPQCritic, TwinQCritic
from skillbank.skills.nets import linear_layers


def sb3_algorithm(model: Any) -> str:
    """``"dqn" | "sac" | "td3" | "ddpg"`` for an SB3 model; ConfigError for anything else."""
    # SB3 loads only to read a user's own SB3 model
    from stable_baselines3 import DDPG, DQN, SAC, TD3  # noqa: PLC0415

    # DDPG subclasses TD3 in SB3: test it first.
    for cls, name in ((DDPG, "ddpg"), (TD3, "td3"), (SAC, "sac"), (DQN, "dqn")):
        if isinstance(model, cls):
            return name
    raise ConfigError(f"unsupported model type {type(model).__name__} (use DQN, SAC, TD3, DDPG)")


def _obs_dim(model: Any, n_fspa_states: int) -> int:
    shape = getattr(model.observation_space, "shape", None)
    if shape is None or len(shape) != 1:
        raise ConfigError(f"the model's observation space must be a flat Box, got {shape}")
    obs_dim = int(shape[0]) - n_fspa_states
    if obs_dim < 1:
        raise ConfigError(
            f"observation of size {shape[0]} cannot hold {n_fspa_states} automaton entries"
        )
    return obs_dim


def _check_flatten(module: Any, what: str) -> None:
    # SB3 loads only to read a user's own SB3 model
    from stable_baselines3.common.torch_layers import FlattenExtractor  # noqa: PLC0415

    extractor = getattr(module, "features_extractor", None)
    if extractor is not None and not isinstance(extractor, FlattenExtractor):
        raise ConfigError(f"{what}: only FlattenExtractor features are supported")


def _check_relu_mlp(seq: nn.Sequential, what: str, tanh_last: bool = False) -> list[int]:
    """Hidden sizes of a Linear/ReLU stack; ConfigError on other layer types."""
    allowed: tuple[type[nn.Module], ...] = (
        (nn.Linear, nn.ReLU, nn.Tanh)
        if tanh_last
        else (
            nn.Linear,
            nn.ReLU,
        )
    )
    for m in seq:
        if not isinstance(m, allowed):
            raise ConfigError(f"{what}: unsupported layer {type(m).__name__} (ReLU MLPs only)")
    return [layer.out_features for layer in linear_layers(seq)[:-1]]


def _copy_linears(src: nn.Sequential, dst: nn.Sequential) -> None:
    dst.load_state_dict(
        {
            f"{j}.{p}": getattr(lin_src, p).detach().clone()
            for lin_src, j in zip(linear_layers(src), _linear_positions(dst), strict=True)
            for p in ("weight", "bias")
        }
    )


def _linear_positions(seq: nn.Sequential) -> list[int]:
    return [i for i, m in enumerate(seq) if isinstance(m, nn.Linear)]


def critic_hidden(model: Any) -> list[int]:
    """The hidden layer sizes of the model's Q-network(s); ConfigError where skillbank cannot
    read them (features other than ``FlattenExtractor``, layers other than Linear/ReLU)."""
    algo = sb3_algorithm(model)
    if algo == "dqn":
        qnet = model.policy.q_net
        _check_flatten(qnet, "DQN q_net")
        return _check_relu_mlp(qnet.q_net, "DQN q_net")
    critic = model.policy.critic
    _check_flatten(critic, f"{algo} critic")
    return _check_relu_mlp(critic.q_networks[0], f"{algo} critic")


def critic_from_sb3(model: Any, n_fspa_states: int) -> Critic:
    """The model's Q-function as a skillbank critic (weights copied, SB3 not referenced)."""
    algo = sb3_algorithm(model)
    obs_dim = _obs_dim(model, n_fspa_states)
    hidden = critic_hidden(model)
    if algo == "dqn":
        qnet = model.policy.q_net
        dqn_critic = MLPQCritic(obs_dim, n_fspa_states, int(model.action_space.n), hidden)
        _copy_linears(qnet.q_net, dqn_critic.net)
        return dqn_critic
    nets = list(model.policy.critic.q_networks)
    space = model.action_space
    twin = TwinQCritic(
        obs_dim, n_fspa_states, int(space.shape[0]), hidden, space.low, space.high, len(nets)
    )
    for src, dst in zip(nets, twin.nets, strict=True):
        _copy_linears(src, dst)  # type: ignore[arg-type]
    return twin


def actor_from_sb3(model: Any, n_fspa_states: int) -> Actor | None:
    """The model's deterministic policy as a skillbank actor (None for DQN)."""
    algo = sb3_algorithm(model)
    if algo == "dqn":
        return None
    obs_dim = _obs_dim(model, n_fspa_states)
    actor = model.policy.actor
    _check_flatten(actor, f"{algo} actor")
    space = model.action_space
    action_dim = int(space.shape[0])
    if algo == "sac":
        if getattr(actor, "use_sde", False):
            raise ConfigError("SAC with gSDE is not supported (use use_sde=False)")
        hidden = [layer.out_features for layer in linear_layers(actor.latent_pi)]
        _check_relu_mlp(actor.latent_pi, "SAC latent_pi")
        gauss = GaussianActor(obs_dim, n_fspa_states, action_dim, hidden, space.low, space.high)
        if hidden:
            _copy_linears(actor.latent_pi, gauss.latent)
        _copy_linears(nn.Sequential(actor.mu), gauss.mu)
        _copy_linears(nn.Sequential(actor.log_std), gauss.log_std)
        return gauss
    hidden = _check_relu_mlp(actor.mu, f"{algo} actor", tanh_last=True)
    if not isinstance(list(actor.mu)[-1], nn.Tanh):
        raise ConfigError(f"{algo} actor: expected a Tanh output layer")
    det = DeterministicActor(obs_dim, n_fspa_states, action_dim, hidden, space.low, space.high)
    _copy_linears(actor.mu, det.mu)
    return det


def unscale_sb3_actions(model: Any, actions: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """SB3 replay actions (``[-1, 1]`` for Box spaces) back in world units."""
    space = model.action_space
    if getattr(space, "shape", None) and len(space.shape) == 1 and hasattr(space, "low"):
        low = np.asarray(space.low, dtype=np.float32)
        high = np.asarray(space.high, dtype=np.float32)
        return (low + 0.5 * (actions.astype(np.float32) + 1.0) * (high - low)).astype(np.float32)
    return actions


def _copy_back(src: nn.Sequential, dst: nn.Sequential) -> None:
    """:func:`_copy_linears` the other way: skillbank's layers into an SB3 network."""
    positions = _linear_positions(dst)
    layers = linear_layers(src)
    if len(layers) != len(positions):
        raise ConfigError(f"{len(layers)} layers cannot fill an SB3 network of {len(positions)}")
    dst.load_state_dict(
        {
            f"{j}.{p}": getattr(lin, p).detach().clone()
            for lin, j in zip(layers, positions, strict=True)
            for p in ("weight", "bias")
        }
    )


def load_into_sb3(model: Any, critic: Any, actor: Any) -> None:
    """A SAC skill's own networks copied into an SB3 SAC model of the same automaton and
    architecture (critics, their targets and the actor): training goes on from the skill.

    ``critic`` is the learner's critic (a :class:`TwinQCritic`; for a shaped skill the inner
    critic of its :class:`~skillbank.skills.shaped.ShapedCritic`), ``actor`` a
    :class:`GaussianActor`.
    """
    if sb3_algorithm(model) != "sac" or not isinstance(actor, GaussianActor):
        raise ConfigError("only a SAC skill's own networks go back into a SAC model")
    if not isinstance(critic, TwinQCritic):
        raise ConfigError(f"a critic of kind {getattr(critic, 'kind', '?')!r} is not SAC's")
    nets = list(model.policy.critic.q_networks)
    if len(nets) != len(critic.nets):
        raise ConfigError(f"{len(critic.nets)} critics for a model of {len(nets)}")
    for src, dst in zip(critic.nets, nets, strict=True):
        _copy_back(src, dst)
    model.policy.critic_target.load_state_dict(model.policy.critic.state_dict())
    sb3_actor = model.policy.actor
    _copy_back(actor.latent, sb3_actor.latent_pi)
    _copy_back(actor.mu, nn.Sequential(sb3_actor.mu))
    _copy_back(actor.log_std, nn.Sequential(sb3_actor.log_std))
