"""Stable-Baselines3 training on the FSPA-augmented MDP.

DQN for discrete worlds (the grid world); SAC, TD3 and DDPG for the plates worlds, with the
seed's 300-200-100 ReLU networks by default. The learner sees :class:`skillbank.sim.FSPAEnv`'s
observation ``world obs ++ one_hot(q)``, so the automaton state is part of every network's input.

SB3 is the trainer, not the storage format: after ``learn`` the weights are copied into
skillbank's plain-torch critic and actor (:mod:`skillbank.skills.sb3_weights`) and SB3's replay
buffer into :class:`Replay` arrays (actions back in world units, FSPA states decoded).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from skillbank.errors import ConfigError
from skillbank.skills.actors import Actor
from skillbank.skills.config import DDPGConfig, DQNConfig, SACConfig, TD3Config
from skillbank.skills.critics import Critic
from skillbank.skills.exact import greedy_policy_of
from skillbank.skills.record import (
    ProgressHook,
    Replay,
    TrainingProgress,
    TrainingRecord,
    summarise_curve,
)
from skillbank.skills.sb3_weights import actor_from_sb3, critic_from_sb3, unscale_sb3_actions

logger = logging.getLogger(__name__)

DeepConfig = DQNConfig | SACConfig | TD3Config | DDPGConfig

# Default reverse-curriculum radii in each world's unit (cells; metres of end-effector distance).
# The plates' regions are 5 cm balls: a start radius of 5 cm lands most curriculum starts inside
# the region, so the automaton advances at reset and the start teaches nothing; 10 cm does not.
_CURRICULUM_RADII = {"skillbank/GridWorld-v0": (1.0, 15.0)}
_PLATES_RADII = (0.1, 0.6)


@dataclass(frozen=True)
class SB3Outcome:
    """The trained SB3 model (the trainer) and what is kept of it."""

    model: Any
    critic: Critic
    actor: Actor | None
    replay: Replay
    record: TrainingRecord


def world_kwargs(world_id: str, horizon: int) -> dict[str, Any]:
    """Constructor arguments that set a world's episode length."""
    if "GridWorld" in world_id:
        return {"horizon": horizon}
    return {"episode_steps": horizon}


def make_env(
    world_id: str, automaton: Any, config: DeepConfig, training: bool = True
) -> gym.Env[Any, Any]:
    """The augmented env; the curriculum and random automaton resets only when ``training``."""
    from stable_baselines3.common.monitor import Monitor

    from skillbank.sim.fspa_env import FSPAEnv, ReverseCurriculum

    world = gym.make(world_id, **world_kwargs(world_id, config.horizon))
    curriculum = None
    if training and config.curriculum:
        r0, r1 = _CURRICULUM_RADII.get(world_id, _PLATES_RADII)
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


def build_model(config: DeepConfig, env: gym.Env[Any, Any]) -> Any:
    """The SB3 algorithm object for ``config`` (CPU, MLP policy, seeded)."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.noise import NormalActionNoise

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
    if config.counterfactual or config.hindsight:
        common["replay_buffer_class"] = counterfactual_buffer_class()
        common["replay_buffer_kwargs"] = {
            "fspa_env": _fspa_env_of(env),
            "counterfactual": config.counterfactual,
            "hindsight": config.hindsight,
            "seed": config.seed,
        }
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
        return sb3.SAC("MlpPolicy", env, tau=config.tau, ent_coef=config.ent_coef, **common)
    if not isinstance(space, gym.spaces.Box):
        raise ConfigError(f"{config.algorithm} needs a Box action space, got {space}")
    sigma = config.action_noise_std * (space.high - space.low) / 2.0
    noise = NormalActionNoise(np.zeros(space.shape), sigma)
    cls = sb3.TD3 if isinstance(config, TD3Config) else sb3.DDPG
    return cls("MlpPolicy", env, tau=config.tau, action_noise=noise, **common)


def _fspa_env_of(env: gym.Env[Any, Any]) -> Any:
    from skillbank.sim.fspa_env import FSPAEnv

    inner: Any = env
    while not isinstance(inner, FSPAEnv):
        if not hasattr(inner, "env"):
            raise ConfigError("counterfactual experience needs an FSPAEnv-wrapped world")
        inner = inner.env
    return inner


def counterfactual_buffer_class() -> type:
    """An SB3 replay buffer that stores each observed transition plus transitions read off it.

    * ``counterfactual``: the same world step from every other non-terminal automaton state
      (:meth:`FSPAEnv.counterfactuals`);
    * ``hindsight = k``: at the end of each episode, ``k`` copies of each of its steps with one
      of the world's goal fields (the plates) moved to where the achieved field (the end
      effector) was at that step or a later one of the episode (HER's "future" strategy,
      Andrychowicz et al. 2017), each from every non-terminal automaton state. The goal fields
      are constant within an episode and nothing in the dynamics depends on them, so the
      relabelled steps are steps of the same world.

    ``observed[i]`` tells the transitions that were taken from the ones read off them.
    """
    from stable_baselines3.common.buffers import ReplayBuffer

    class CounterfactualReplayBuffer(ReplayBuffer):
        def __init__(
            self,
            *args: Any,
            fspa_env: Any = None,
            counterfactual: bool = True,
            hindsight: int = 0,
            seed: int = 0,
            **kwargs: Any,
        ) -> None:
            super().__init__(*args, **kwargs)
            if fspa_env is None or self.n_envs != 1:
                raise ConfigError("counterfactual experience needs one FSPAEnv (n_envs = 1)")
            self.fspa_env = fspa_env
            self.counterfactual = bool(counterfactual)
            self.hindsight = int(hindsight)
            self.slices = fspa_env.goal_slices() if self.hindsight else None
            if self.hindsight and self.slices is None:
                raise ConfigError("hindsight relabelling needs a world with goal fields")
            self.rng = np.random.default_rng(seed)
            self.observed = np.zeros(self.buffer_size, dtype=bool)
            self.episode: list[tuple[Any, ...]] = []

        def _put(
            self, state: Any, q: int, nxt: Any, q2: int, action: Any, r: float, end: bool, cut: bool
        ) -> None:
            env = self.fspa_env
            self.observed[self.pos] = False
            super().add(
                env.encode_state(state, q)[None, :],
                env.encode_state(nxt, q2)[None, :],
                action,
                np.array([r], dtype=np.float32),
                np.array([end or cut]),
                [{"TimeLimit.truncated": cut and not end}],
            )

        def add(
            self,
            obs: np.ndarray[Any, Any],
            next_obs: np.ndarray[Any, Any],
            action: np.ndarray[Any, Any],
            reward: np.ndarray[Any, Any],
            done: np.ndarray[Any, Any],
            infos: list[dict[str, Any]],
        ) -> None:
            self.observed[self.pos] = True
            super().add(obs, next_obs, action, reward, done, infos)
            env = self.fspa_env
            truncated = bool(infos[0].get("TimeLimit.truncated", False))
            # our worlds never terminate by themselves; any other termination is the automaton's
            q_next = int(infos[0].get("fspa_state", -1))
            world_done = bool(done[0]) and not truncated and q_next >= 0
            world_done = world_done and not env.automaton.is_terminal(q_next)
            n = int(env.signature.dim)
            state, nxt = obs[0, :n].astype(np.float64), next_obs[0, :n].astype(np.float64)
            if self.counterfactual:
                for q, q2, r, terminated in env.counterfactuals(obs[0], next_obs[0], world_done):
                    self._put(state, q, nxt, q2, action, r, terminated, truncated)
            if self.hindsight:
                self.episode.append((state, nxt, action.copy(), world_done, truncated))
                if bool(done[0]):
                    self._relabel_episode()
                    self.episode = []

        def _relabel_episode(self) -> None:
            env = self.fspa_env
            assert self.slices is not None
            goals, (a0, a1) = self.slices
            steps = len(self.episode)
            states = env.automaton.non_terminal_states()
            for t, (state, nxt, action, world_done, truncated) in enumerate(self.episode):
                for _ in range(self.hindsight):
                    reached = self.episode[int(self.rng.integers(t, steps))][1][a0:a1]
                    g0, g1 = goals[int(self.rng.integers(len(goals)))]
                    s, s2 = state.copy(), nxt.copy()
                    s[g0:g1] = reached
                    s2[g0:g1] = reached
                    for q in states:
                        q2, r, terminated = env.transition_from(int(q), s, s2, world_done)
                        self._put(s, int(q), s2, q2, action, r, terminated, truncated)

    return CounterfactualReplayBuffer


def progress_callback(total: int, hook: ProgressHook | None, show_bar: bool) -> Any:
    """An SB3 callback: tqdm bar, episode returns, and the user's hook every 1% of the run."""
    from stable_baselines3.common.callbacks import BaseCallback
    from tqdm import tqdm

    class _Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.steps: list[int] = []
            self.returns: list[float] = []
            self.bar: Any = None
            self.every = max(1, total // 100)

        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, disable=not show_bar, desc="training", unit="step")

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                if "episode" in info:
                    self.steps.append(int(self.num_timesteps))
                    self.returns.append(float(info["episode"]["r"]))
            self.bar.update(1)
            if hook is not None and self.num_timesteps % self.every == 0:
                recent = float(np.mean(self.returns[-50:])) if self.returns else None
                hook(TrainingProgress(int(self.num_timesteps), total, recent))
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return _Progress()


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


def train_sb3(
    world_id: str,
    automaton: Any,
    config: DeepConfig,
    progress: ProgressHook | None = None,
    show_progress_bar: bool = False,
) -> SB3Outcome:
    """Train ``config``'s algorithm on ``world_id`` x ``automaton`` for ``config.budget`` steps.

    The record holds the evaluation success rate over ``config.eval_episodes`` deterministic
    episodes on the plain env (no curriculum, no random automaton reset, no step penalty), the
    return curve, budget and wall time; on a world with an exact model also the exact success
    probability of the critic's greedy policy.
    """
    if not isinstance(config, DeepConfig):
        raise ConfigError(f"train_sb3 takes a DQN/SAC/TD3/DDPG config, not {type(config).__name__}")
    start = time.perf_counter()
    env = make_env(world_id, automaton, config)
    model = build_model(config, env)
    callback = progress_callback(config.budget, progress, show_progress_bar)
    model.learn(total_timesteps=config.budget, callback=callback)
    train_time = time.perf_counter() - start
    critic, actor, replay = sb3_parts(model, automaton, config)
    eval_env = make_env(world_id, automaton, config, training=False)
    rate, mean_ret, _ = evaluate(model, eval_env, config.eval_episodes, config.seed + 10_000)
    metrics: dict[str, float] = {"train_time_s": train_time}
    exact = _exact_success(eval_env, automaton, critic, config.horizon)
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


def sb3_parts(
    model: Any, automaton: Any, config: DeepConfig
) -> tuple[Critic, Actor | None, Replay]:
    """What a skill keeps of a trained SB3 model: the task reward's critic (corrected back when
    shaped), the actor and the observed transitions with their task rewards."""
    from skillbank.skills.shaped import shaped_critic, task_rewards

    n_q = int(automaton.encoding_dim)
    critic = shaped_critic(critic_from_sb3(model, n_q), automaton, config)
    replay = task_rewards(replay_from_sb3(model, n_q, config.replay_keep), automaton, config)
    return critic, actor_from_sb3(model, n_q), replay


def _exact_success(
    env: gym.Env[Any, Any], automaton: Any, critic: Critic, horizon: int
) -> dict[str, float] | None:
    """Exact success of the greedy policy of a discrete critic, where the world has a model."""
    exact_model = getattr(env.unwrapped, "exact_model", None)
    if exact_model is None or not critic.discrete:
        return None
    from skillbank.skills.exact import augment, optimal_success_probability, success_probability

    aug = augment(exact_model(), automaton)
    policy = greedy_policy_of(critic, aug.cell_obs, aug.n_q)
    return {
        "exact_success_probability": success_probability(policy, aug, horizon),
        "optimal_success_probability": optimal_success_probability(aug, horizon),
    }
