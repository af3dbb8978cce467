"""Stable-Baselines3 training on the FSPA-augmented MDP.

DQN for discrete worlds (the grid world); SAC, TD3 and DDPG for the plates worlds, with the
thesis' 300-200-100 ReLU networks by default. The learner sees :class:`skillbank.sim.FSPAEnv`'s
observation ``world obs ++ one_hot(q)``, so the automaton state is part of every network's input.

SB3 is the trainer, not the storage format: after ``learn`` the weights are copied into
skillbank's plain-torch critic and actor and SB3's replay buffer into :class:`Replay` arrays
(:func:`skillbank.skills.sb3_parts.sb3_parts`). This module is the entry point; one concern
each lives in its own module:

* :mod:`~skillbank.skills.sb3_env`: the augmented env of training and evaluation;
* :mod:`~skillbank.skills.sb3_model`: the SB3 algorithm object of a config;
* :mod:`~skillbank.skills.sb3_buffer`: the counterfactual and hindsight replay buffer;
* :mod:`~skillbank.skills.sb3_progress`: the progress callback;
* :mod:`~skillbank.skills.sb3_eval`: the record's rollouts and exact success;
* :mod:`~skillbank.skills.sb3_parts`: what a skill keeps of a model;
* :mod:`~skillbank.skills.sb3_weights`: the weights copied into skillbank's networks.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

from skillbank.errors import ConfigError
from skillbank.skills.actors import Actor
from skillbank.skills.checkpoint import Checkpointer
from skillbank.skills.config import DeepConfig
from skillbank.skills.critics import Critic
from skillbank.skills.record import ProgressHook, Replay, TrainingRecord, summarise_curve
from skillbank.skills.sb3_env import make_env
from skillbank.skills.sb3_eval import evaluate, exact_success
from skillbank.skills.sb3_model import build_model
from skillbank.skills.sb3_parts import replay_from_sb3, sb3_parts

logger = logging.getLogger(__name__)

__all__ = [
    "DeepConfig",
    "SB3Outcome",
    "build_model",
    "evaluate",
    "make_env",
    "replay_from_sb3",
    "sb3_parts",
    "train_sb3",
]


@dataclass(frozen=True)
class SB3Outcome:
    """The trained SB3 model (the trainer) and what is kept of it."""

    model: Any
    critic: Critic
    actor: Actor | None
    replay: Replay
    record: TrainingRecord


def train_sb3(
    world_id: str,
    automaton: Any,
    config: DeepConfig,
    progress: ProgressHook | None = None,
    show_progress_bar: bool = False,
    checkpoints: Checkpointer | None = None,
) -> SB3Outcome:
    """Train ``config``'s algorithm on ``world_id`` x ``automaton`` for ``config.budget`` steps.

    The record holds the evaluation success rate over ``config.eval_episodes`` deterministic
    episodes on the plain env (no curriculum, no random automaton reset, no step penalty), the
    return curve, budget and wall time; on a world with an exact model also the exact success
    probability of the critic's greedy policy.

    ``checkpoints`` saves the run's whole state at episode boundaries every
    ``checkpoints.every_steps`` steps and gives the state to resume from
    (:mod:`~skillbank.skills.sb3_checkpoint`): a resumed run ends where an uninterrupted one of
    the same config ends.
    """
    if not isinstance(config, DeepConfig):
        raise ConfigError(f"train_sb3 takes a DQN/SAC/TD3/DDPG config, not {type(config).__name__}")
    # SB3 and tqdm load with the callback's module, when training starts
    from skillbank.skills.sb3_checkpoint import learn_resumable  # noqa: PLC0415
    from skillbank.skills.sb3_progress import progress_callback  # noqa: PLC0415

    start = time.perf_counter()
    env = make_env(world_id, automaton, config)
    model = build_model(config, env)
    callback = progress_callback(config.budget, progress, show_progress_bar)
    resumed = None if checkpoints is None else checkpoints.resume()
    learn_resumable(model, config, config.budget, callback, checkpoints, resumed)
    train_time = time.perf_counter() - start
    critic, actor, replay = sb3_parts(model, automaton, config)
    eval_env = make_env(world_id, automaton, config, training=False)
    rate, mean_ret, _ = evaluate(model, eval_env, config.eval_episodes, config.seed + 10_000)
    metrics: dict[str, float] = {"train_time_s": train_time}
    exact = exact_success(eval_env, automaton, critic, config.horizon)
    if exact is not None:
        metrics.update(exact)
    record = TrainingRecord(
        algorithm=config.algorithm,
        budget=config.budget,
        wall_time_s=time.perf_counter() - start,
        eval_episodes=config.eval_episodes,
        eval_success_rate=rate,
        eval_mean_return=mean_ret,
        return_curve=summarise_curve(callback.steps, callback.returns),
        metrics=metrics,
    )
    logger.info("%s on %s: success %.3f in %.1fs", config.algorithm, world_id, rate, train_time)
    return SB3Outcome(model, critic, actor, replay, record)
