"""A Stable-Baselines3 replay buffer that adds counterfactual and hindsight experience.

It is wired into a model by name (``replay_buffer_class``, :func:`skillbank.skills.sb3_model.
build_model`), as SB3 wires its own buffers. Importing this module imports SB3.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer

from skillbank.errors import ConfigError


def fspa_env_of(env: gym.Env[Any, Any]) -> Any:
    """The :class:`skillbank.sim.FSPAEnv` inside ``env``'s wrappers; ConfigError if none."""
    from skillbank.sim.fspa_env import FSPAEnv

    inner: Any = env
    while not isinstance(inner, FSPAEnv):
        if not hasattr(inner, "env"):
            raise ConfigError("counterfactual experience needs an FSPAEnv-wrapped world")
        inner = inner.env
    return inner


class CounterfactualReplayBuffer(ReplayBuffer):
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

    :param fspa_env: the one :class:`FSPAEnv` the model steps (``n_envs = 1``).
    :param counterfactual: add the counterfactual automaton states of every step.
    :param hindsight: relabelled copies of each step (0 for none).
    :param seed: seed of the relabelling's random choices.
    """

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
