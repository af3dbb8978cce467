"""What a skill keeps of a Stable-Baselines3 model: its critic, its actor, its replay.

:func:`sb3_parts` is the one place that reads them off a model, for a model trained here
(:func:`skillbank.skills.sb3.train_sb3`) and for a user's own (:mod:`skillbank.skills.export`).
The weights are copied by :mod:`skillbank.skills.sb3_weights`; the replay buffer becomes
:class:`Replay` arrays (actions back in world units, FSPA states decoded).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from skillbank.skills.actors import Actor
from skillbank.skills.config import DeepConfig
from skillbank.skills.critics import Critic
from skillbank.skills.record import Replay
from skillbank.skills.sb3_weights import (
    actor_from_sb3,
    critic_from_sb3,
    sb3_algorithm,
    unscale_sb3_actions,
)
from skillbank.skills.shaped import shaped_critic, task_rewards


def replay_from_sb3(model: Any, n_fspa_states: int, keep: int) -> Replay:
    """The last ``keep`` transitions of the model's replay buffer as :class:`Replay`."""
    buf = model.replay_buffer
    size = buf.buffer_size if buf.full else buf.pos
    order = (np.arange(size) + (buf.pos if buf.full else 0)) % buf.buffer_size
    observed = getattr(buf, "observed", None)
    if observed is not None:  # counterfactual copies are not the skill's experience
        order = order[observed[order]]
    order = order[-keep:]
    obs = buf.observations[order, 0].astype(np.float32)
    nxt = buf.next_observations[order, 0].astype(np.float32)
    actions = buf.actions[order, 0]
    if isinstance(model.action_space, gym.spaces.Discrete):
        actions = actions.reshape(-1).astype(np.int64)
    else:
        actions = unscale_sb3_actions(model, actions)
    timeouts = buf.timeouts[order, 0].astype(bool)
    terminated = buf.dones[order, 0].astype(bool) & ~timeouts
    split = obs.shape[1] - n_fspa_states
    return Replay(
        obs=np.ascontiguousarray(obs[:, :split]),
        actions=np.ascontiguousarray(actions),
        rewards=buf.rewards[order, 0].astype(np.float32),
        next_obs=np.ascontiguousarray(nxt[:, :split]),
        terminated=terminated,
        fspa_q=np.argmax(obs[:, split:], axis=1).astype(np.int64),
        fspa_next_q=np.argmax(nxt[:, split:], axis=1).astype(np.int64),
    )


def replay_of_model(model: Any, n_fspa_states: int, keep: int) -> Replay:
    """:func:`replay_from_sb3`, or empty arrays of the model's shapes where the model has no
    transitions (a model loaded from a file keeps no replay buffer)."""
    buf = getattr(model, "replay_buffer", None)
    if buf is not None and (buf.full or buf.pos > 0):
        return replay_from_sb3(model, n_fspa_states, keep)
    obs_dim = int(model.observation_space.shape[0]) - n_fspa_states
    discrete = sb3_algorithm(model) == "dqn"
    act_shape: tuple[int, ...] = (0,) if discrete else (0, int(model.action_space.shape[0]))
    return Replay(
        obs=np.zeros((0, obs_dim), np.float32),
        actions=np.zeros(act_shape, np.int64 if discrete else np.float32),
        rewards=np.zeros(0, np.float32),
        next_obs=np.zeros((0, obs_dim), np.float32),
        terminated=np.zeros(0, bool),
        fspa_q=np.zeros(0, np.int64),
        fspa_next_q=np.zeros(0, np.int64),
    )


def sb3_parts(
    model: Any, automaton: Any, config: DeepConfig, replay_keep: int | None = None
) -> tuple[Critic, Actor | None, Replay]:
    """What a skill keeps of a trained SB3 model: the task reward's critic (corrected back when
    shaped), the actor and the last ``replay_keep`` (default ``config.replay_keep``) observed
    transitions with their task rewards."""
    n_q = int(automaton.encoding_dim)
    keep = config.replay_keep if replay_keep is None else replay_keep
    critic = shaped_critic(critic_from_sb3(model, n_q), automaton, config)
    replay = task_rewards(replay_of_model(model, n_q, keep), automaton, config)
    return critic, actor_from_sb3(model, n_q), replay
