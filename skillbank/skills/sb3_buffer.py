"""A Stable-Baselines3 replay buffer that adds counterfactual and hindsight experience.

It is wired into a model by name (``replay_buffer_class``, :func:`skillbank.skills.sb3_model.
build_model`), as SB3 wires its own buffers. Importing this module imports SB3.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.buffers import ReplayBuffer

from skillbank.errors import ConfigError
from skillbank.sim.fspa_env import FSPAEnv
from skillbank.sim.relabel import transitions_from
from skillbank.skills.sb3_env import wrapper_of

logger = logging.getLogger(__name__)


def fspa_env_of(env: gym.Env[Any, Any]) -> Any:
    """The :class:`skillbank.sim.FSPAEnv` inside ``env``'s wrappers; ConfigError if none."""
    found = wrapper_of(env, FSPAEnv)
    if found is None:
        raise ConfigError("counterfactual experience needs an FSPAEnv-wrapped world")
    return found


def put_rows(
    buf: ReplayBuffer,
    states: tuple[NDArray[np.float64], NDArray[np.float64]],
    codes: tuple[Sequence[NDArray[Any]], Sequence[NDArray[Any]]],
    actions: NDArray[Any],
    rewards: Sequence[float],
    ends: Sequence[bool],
    cuts: Sequence[bool],
) -> None:
    """Rows ``i`` into an SB3 replay buffer of one environment, in one block of its arrays
    (wrapping around the ring as SB3's ``add`` does): the world states before and after
    (``states``), the automaton codes before and after (``codes``), actions in the learner's
    units, rewards, and whether each row ends (``ends``) or is cut by the time limit
    (``cuts``). Rows written so are marked as not observed where the buffer keeps that mark
    (:class:`CounterfactualReplayBuffer`): they are read off steps, not taken."""
    before, after = states
    m = len(rewards)
    if m == 0:
        return
    n = before.shape[1]
    idx = (buf.pos + np.arange(m)) % buf.buffer_size
    obs = np.empty((m, buf.observations.shape[-1]), dtype=np.float32)
    obs[:, :n] = before
    obs[:, n:] = codes[0]
    nxt = np.empty_like(obs)
    nxt[:, :n] = after
    nxt[:, n:] = codes[1]
    end = np.asarray(ends, dtype=bool)
    cut = np.asarray(cuts, dtype=bool)
    observed = getattr(buf, "observed", None)
    if observed is not None:
        observed[idx] = False
    buf.observations[idx, 0] = obs
    buf.next_observations[idx, 0] = nxt
    buf.actions[idx, 0] = actions.reshape(m, buf.action_dim)
    buf.rewards[idx, 0] = np.asarray(rewards, dtype=np.float32)
    buf.dones[idx, 0] = end | cut
    if buf.handle_timeout_termination:
        buf.timeouts[idx, 0] = cut & ~end
    if buf.pos + m >= buf.buffer_size:
        buf.full = True
    buf.pos = int((buf.pos + m) % buf.buffer_size)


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
    :param batched: read a step's counterfactuals, and an episode's relabelled steps, off the
        world steps in one batch (:func:`skillbank.sim.relabel.transitions_from`) and write them
        into the arrays as one block; ``False`` does it one transition at a time (the older
        path, kept to check and measure the batched one against). Both store the same
        transitions in the same order and draw the same random numbers.
    """

    def __init__(
        self,
        *args: Any,
        fspa_env: Any = None,
        counterfactual: bool = True,
        hindsight: int = 0,
        seed: int = 0,
        batched: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        if fspa_env is None or self.n_envs != 1:
            raise ConfigError("counterfactual experience needs one FSPAEnv (n_envs = 1)")
        self.fspa_env = fspa_env
        self.counterfactual = bool(counterfactual)
        self.hindsight = int(hindsight)
        self.slices = fspa_env.goal_slices() if self.hindsight else None
        self.sources = [int(q) for q in fspa_env.automaton.non_terminal_states()]
        if self.hindsight and self.slices is None:
            # an optional capability: the aid is off where the world lacks it, and says so
            logger.warning(
                "world %s declares no goal fields: hindsight relabelling is off",
                getattr(fspa_env.unwrapped, "world_id", "?"),
            )
            self.hindsight = 0
        self.rng = np.random.default_rng(seed)
        self.batched = bool(batched) and not self.optimize_memory_usage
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
        """Store the observed step, then its counterfactual steps (every other automaton
        state reading the same world step) and, at an episode's end, its relabelled steps."""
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
        if self.counterfactual and self.batched:
            self._add_counterfactuals(obs[0], state, nxt, action, world_done, truncated)
        elif self.counterfactual:
            for q, q2, r, terminated in env.counterfactuals(obs[0], next_obs[0], world_done):
                self._put(state, q, nxt, q2, action, r, terminated, truncated)
        if self.hindsight:
            self.episode.append((state, nxt, action.copy(), world_done, truncated))
            if bool(done[0]):
                if self.batched:
                    self._relabel_episode_batched()
                else:
                    self._relabel_episode()
                self.episode = []

    def _put_block(
        self,
        states: NDArray[np.float64],
        qs: Sequence[int],
        nexts: NDArray[np.float64],
        q2s: Sequence[int],
        actions: NDArray[Any],
        rewards: Sequence[float],
        ends: Sequence[bool],
        cuts: Sequence[bool],
    ) -> None:
        """Rows ``i`` as :meth:`_put` would write them one by one, in one block of the arrays
        (wrapping around the ring as SB3's ``add`` does)."""
        env = self.fspa_env
        codes = [env._facts(int(q))[0] for q in qs], [env._facts(int(q))[0] for q in q2s]
        put_rows(self, (states, nexts), codes, actions, rewards, ends, cuts)

    def _add_counterfactuals(
        self,
        obs: NDArray[Any],
        state: NDArray[np.float64],
        nxt: NDArray[np.float64],
        action: NDArray[Any],
        world_done: bool,
        truncated: bool,
    ) -> None:
        """The step read from every other non-terminal automaton state, as one block."""
        env = self.fspa_env
        n = state.shape[0]
        code = np.asarray(obs[n:], dtype=np.float64)
        qs = [q for q in self.sources if not np.array_equal(env._facts(q)[0], code)]
        m = len(qs)
        states = np.broadcast_to(state, (m, n))
        nexts = np.broadcast_to(nxt, (m, n))
        q2s, rewards, ends = transitions_from(env, qs, states, nexts, [world_done] * m)
        actions = np.broadcast_to(action.reshape(1, -1), (m, action.size))
        self._put_block(states, qs, nexts, q2s, actions, rewards, ends, [truncated] * m)

    def _hindsight_steps(
        self,
    ) -> Iterator[tuple[int, NDArray[np.float64], NDArray[np.float64]]]:
        """``(t, s, s')`` of every relabelled copy of the episode's steps, in order: a goal
        field set to what a later step of the episode reached (HER's "future")."""
        assert self.slices is not None
        goals, (a0, a1) = self.slices
        steps = len(self.episode)
        for t, (state, nxt, _, _, _) in enumerate(self.episode):
            for _ in range(self.hindsight):
                reached = self.episode[int(self.rng.integers(t, steps))][1][a0:a1]
                g0, g1 = goals[int(self.rng.integers(len(goals)))]
                s, s2 = state.copy(), nxt.copy()
                s[g0:g1] = reached
                s2[g0:g1] = reached
                yield t, s, s2

    def _relabel_episode(self) -> None:
        env = self.fspa_env
        states = env.automaton.non_terminal_states()
        for t, s, s2 in self._hindsight_steps():
            _, _, action, world_done, truncated = self.episode[t]
            for q in states:
                q2, r, terminated = env.transition_from(int(q), s, s2, world_done)
                self._put(s, int(q), s2, q2, action, r, terminated, truncated)

    def _relabel_episode_batched(self) -> None:
        """:meth:`_relabel_episode` with every relabelled step of the episode in one block: the
        same random draws in the same order, the same rows in the same order."""
        env = self.fspa_env
        sources = self.sources
        relabelled: list[NDArray[np.float64]] = []
        relabelled_next: list[NDArray[np.float64]] = []
        at: list[int] = []
        for t, s, s2 in self._hindsight_steps():
            relabelled.append(s)
            relabelled_next.append(s2)
            at.append(t)
        k = len(sources)
        states = np.repeat(np.asarray(relabelled), k, axis=0)
        nexts = np.repeat(np.asarray(relabelled_next), k, axis=0)
        rows = np.repeat(np.asarray(at, dtype=np.int64), k)
        qs = sources * len(at)
        world_done = [bool(self.episode[t][3]) for t in rows.tolist()]
        cuts = [bool(self.episode[t][4]) for t in rows.tolist()]
        actions = np.asarray([self.episode[t][2].reshape(-1) for t in rows.tolist()])
        q2s, rewards, ends = transitions_from(env, qs, states, nexts, world_done)
        self._put_block(states, qs, nexts, q2s, actions, rewards, ends, cuts)
