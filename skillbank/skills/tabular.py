"""Tabular Q-learning on the FSPA-augmented MDP of a world with an exact model (Watkins 1989;
the thesis' sec 6.6.1, on the grid world).

Many episodes run in parallel in numpy. Transitions are sampled from the world's exact model
``P(s' | s, a)`` (the same dynamics the world's env samples, which its tests check) and the
automaton's own step and reward, tabulated once per ``(q, cell)``:

    Q(s,q,a) += lr * (r(q,s') + discount (1 - stops(q,s')) max_a' Q(s',q',a') - Q(s,q,a))

where ``stops(q, s')`` is ``q'`` terminal or ``s'`` one of the model's end cells (a toy-text
world's holes and goal under ``termination = "end"``). Exploration is uniformly random
(off-policy, as in the thesis), and episodes start in a random ``(cell, q)`` (never in an end
cell) so every augmented state is visited. Episodes are truncated at the horizon (the target
still bootstraps there: truncation is not termination).

With a :class:`~skillbank.skills.checkpoint.Checkpointer` the learner saves its whole state
(the table, the episodes' positions and returns, the replay ring, the episode log and the
random generator's state) every ``every_steps`` environment steps, and resumes from the state
it is given: a run resumed from a checkpoint ends with the table an uninterrupted run of the
same seed and config ends with.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError, ConfigError, ShapeError
from skillbank.skills.checkpoint import Checkpointer, TrainerState
from skillbank.skills.config import TabularQConfig
from skillbank.skills.critics import TabularCritic
from skillbank.skills.exact import AugmentedModel, greedy_policy, success_probability
from skillbank.skills.record import (
    HOOK_EVERY_S,
    ProgressHook,
    Replay,
    TrainingProgress,
    TrainingRecord,
    summarise_curve,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TabularOutcome:
    """A trained table, a sample of its transitions and the run's record."""

    critic: TabularCritic
    replay: Replay
    record: TrainingRecord


class _Episodes:
    """State of ``n`` parallel episodes of the augmented MDP."""

    def __init__(self, aug: AugmentedModel, n: int, random_q: bool, rng: np.random.Generator):
        self.aug = aug
        self.rng = rng
        self.random_q = random_q
        self.live_q = np.flatnonzero(~aug.terminal)
        # Start cells whose initial automaton state is not already terminal, and never a
        # cell whose entering ends the episode (nothing is decided there).
        open_cells = np.ones(aug.n_cells, dtype=bool) if aug.ends is None else ~aug.ends
        self.cells = None if aug.ends is None else np.flatnonzero(open_cells)
        self.start_cells = np.flatnonzero(~aug.terminal[aug.initial_q] & open_cells)
        if len(self.live_q) == 0 or (not random_q and len(self.start_cells) == 0):
            raise ConfigError("the automaton has no non-terminal state to learn in")
        if self.cells is not None and len(self.cells) == 0:
            raise ConfigError("every cell of the model ends the episode")
        self.s = np.zeros(n, dtype=np.int64)
        self.q = np.zeros(n, dtype=np.int64)
        self.t = np.zeros(n, dtype=np.int64)
        self.ret = np.zeros(n)
        self.reset(np.arange(n))

    def reset(self, idx: NDArray[np.int64]) -> None:
        if self.random_q:
            k = len(idx)
            if self.cells is None:
                self.s[idx] = self.rng.integers(self.aug.n_cells, size=k)
            else:
                self.s[idx] = self.rng.choice(self.cells, size=k)
            self.q[idx] = self.rng.choice(self.live_q, size=k)
        else:
            self.s[idx] = self.rng.choice(self.start_cells, size=len(idx))
            self.q[idx] = self.aug.initial_q[self.s[idx]]
        self.t[idx] = 0
        self.ret[idx] = 0.0


def sample_next_cells(
    cum_p: NDArray[np.float64], s: NDArray[np.int64], a: NDArray[np.int64], rng: np.random.Generator
) -> NDArray[np.int64]:
    """``s' ~ P(. | s, a)`` by inverting the cumulative distribution ``cum_p[s, a, :]``."""
    u = rng.random(len(s))[:, None]
    nxt = (cum_p[s, a] < u).sum(axis=1)
    return np.asarray(np.minimum(nxt, cum_p.shape[2] - 1), dtype=np.int64)


def q_learning(
    aug: AugmentedModel,
    config: TabularQConfig,
    width: int,
    height: int,
    progress: ProgressHook | None = None,
    initial: NDArray[Any] | None = None,
    checkpoints: Checkpointer | None = None,
) -> TabularOutcome:
    """Learn ``Q[s, q, a]`` with the config's settings; returns critic, replay and record.

    ``initial`` (``(n_cells, n_q, n_actions)``) is the table learning starts from (a warm
    start, e.g. a composition's critic read in the spec's automaton states); zeros otherwise.

    Duplicate ``(s, q, a)`` in one parallel step are averaged, so the effective step size per
    entry never exceeds ``lr`` (a plain scatter-add would multiply it by the count).
    ``checkpoints`` saves the learner's state as it goes and gives the state to resume from
    (see the module docstring).
    """
    rng = np.random.default_rng(config.seed)
    start = time.perf_counter()
    n_sa = aug.n_cells * aug.n_q * aug.n_actions
    table = _initial_table(aug, initial)
    cum_p = np.cumsum(aug.P, axis=2)
    eps = _Episodes(aug, config.n_envs, config.random_automaton_reset, rng)
    n_steps = max(1, config.n_updates // config.n_envs)
    replay = _ReplayRing(config.replay_size)
    ep_steps: list[int] = []
    ep_returns: list[float] = []
    report_every = max(1, n_steps // 20)
    reported = time.monotonic()
    first = 0
    resumed = None if checkpoints is None else checkpoints.resume()
    if resumed is not None:
        first = _restore(resumed, config, table, eps, replay, ep_steps, ep_returns)
    every = 0 if checkpoints is None else max(int(checkpoints.every_steps), 0)
    for step in range(first, n_steps):
        lr = _learning_rate(config, step, n_steps)
        a = rng.integers(aug.n_actions, size=config.n_envs)
        s2 = sample_next_cells(cum_p, eps.s, a, rng)
        q2 = aug.next_q[eps.q, s2]
        r = aug.reward[eps.q, s2]
        term = aug.terminal[q2] if aug.ends is None else aug.terminal[q2] | aug.ends[s2]
        q_next = table.reshape(aug.n_cells, aug.n_q, aug.n_actions)[s2, q2].max(axis=1)
        flat = (eps.s * aug.n_q + eps.q) * aug.n_actions + a
        td = r + config.discount * ~term * q_next - table[flat]
        sums = np.bincount(flat, weights=td, minlength=n_sa)
        counts = np.bincount(flat, minlength=n_sa)
        table += lr * sums / np.maximum(counts, 1)
        replay.add(eps.s, a, r, s2, term, eps.q, q2)
        eps.ret += r
        eps.s, eps.q, eps.t = s2, q2, eps.t + 1
        done = np.flatnonzero(term | (eps.t >= config.horizon))
        if len(done):
            ep_returns.extend(eps.ret[done].tolist())
            ep_steps.extend([(step + 1) * config.n_envs] * len(done))
            eps.reset(done)
        if checkpoints is not None and every and _crosses(step, config.n_envs, every, n_steps):
            checkpoints.save(_state(config, step + 1, table, eps, replay, ep_steps, ep_returns))
        due = (step + 1) % report_every == 0 or step == n_steps - 1
        if progress is not None and (due or time.monotonic() - reported >= HOOK_EVERY_S):
            recent = float(np.mean(ep_returns[-500:])) if ep_returns else None
            progress(TrainingProgress((step + 1) * config.n_envs, n_steps * config.n_envs, recent))
            reported = time.monotonic()
    q_table = table.reshape(aug.n_cells, aug.n_q, aug.n_actions)
    q_table[:, aug.terminal, :] = 0.0
    critic = TabularCritic(q_table.astype(np.float32), width, height, "y_major")
    record = _record(
        aug, q_table, config, n_steps, time.perf_counter() - start, ep_steps, ep_returns
    )
    return TabularOutcome(critic, replay.to_replay(aug.cell_obs), record)


def _initial_table(aug: AugmentedModel, initial: NDArray[Any] | None) -> NDArray[np.float64]:
    """The flat table learning starts from: ``initial`` (checked) or zeros."""
    if initial is None:
        return np.zeros(aug.n_cells * aug.n_q * aug.n_actions)
    shape = (aug.n_cells, aug.n_q, aug.n_actions)
    if np.shape(initial) != shape:
        raise ShapeError(f"an initial Q table of shape {np.shape(initial)}, not {shape}")
    return np.asarray(initial, dtype=np.float64).reshape(-1).copy()


_TRAINER = "tabular_q"
_EPISODES = ("s", "q", "t", "ret")


def _crosses(step: int, n_envs: int, every: int, n_steps: int) -> bool:
    """Whether iteration ``step`` passes a multiple of ``every`` environment steps (the last
    iteration never: the run is over)."""
    return step + 1 < n_steps and (step + 1) * n_envs // every > step * n_envs // every


def _state(
    config: TabularQConfig,
    steps: int,
    table: NDArray[np.float64],
    eps: _Episodes,
    replay: _ReplayRing,
    ep_steps: list[int],
    ep_returns: list[float],
) -> TrainerState:
    arrays: dict[str, NDArray[Any]] = {"table": table.copy()}
    arrays.update({f"episodes.{k}": getattr(eps, k).copy() for k in _EPISODES})
    arrays.update({f"replay.{k}": v.copy() for k, v in replay.cols.items()})
    arrays["log.steps"] = np.asarray(ep_steps, dtype=np.int64)
    arrays["log.returns"] = np.asarray(ep_returns, dtype=np.float64)
    meta = {
        "iteration": steps,
        "config": config.to_dict(),
        "rng": eps.rng.bit_generator.state,
        "replay": {"pos": replay.pos, "n": replay.n},
    }
    return TrainerState(_TRAINER, steps * config.n_envs, arrays, meta)


def _restore(
    state: TrainerState,
    config: TabularQConfig,
    table: NDArray[np.float64],
    eps: _Episodes,
    replay: _ReplayRing,
    ep_steps: list[int],
    ep_returns: list[float],
) -> int:
    """Load ``state`` into the learner's parts; the iteration to go on from."""
    if state.trainer != _TRAINER or dict(state.meta.get("config", {})) != config.to_dict():
        raise ArtifactError("the checkpoint is of another training (trainer or config differ)")
    arrays = state.arrays
    if "table" not in arrays or np.shape(arrays["table"]) != table.shape:
        raise ArtifactError("the checkpoint's table has another shape than this training's")
    table[:] = arrays["table"]
    for k in _EPISODES:
        getattr(eps, k)[:] = arrays[f"episodes.{k}"]
    replay.cols = {
        k: arrays[f"replay.{k}"].copy() for k in _ReplayRing.NAMES if f"replay.{k}" in arrays
    }
    replay.pos, replay.n = int(state.meta["replay"]["pos"]), int(state.meta["replay"]["n"])
    ep_steps[:] = arrays["log.steps"].tolist()
    ep_returns[:] = arrays["log.returns"].tolist()
    eps.rng.bit_generator.state = dict(state.meta["rng"])
    return int(state.meta["iteration"])


def _learning_rate(config: TabularQConfig, step: int, n_steps: int) -> float:
    if config.lr_final is None:
        return config.learning_rate
    frac = step / max(1, n_steps - 1)
    return config.learning_rate + frac * (config.lr_final - config.learning_rate)


def _record(
    aug: AugmentedModel,
    q_table: NDArray[np.float64],
    config: TabularQConfig,
    n_steps: int,
    wall: float,
    ep_steps: list[int],
    ep_returns: list[float],
) -> TrainingRecord:
    policy = greedy_policy(q_table)
    rng = np.random.default_rng(config.seed + 1)
    rate, mean_ret = evaluate_policy(aug, policy, config.eval_episodes, config.horizon, rng)
    exact = success_probability(policy, aug, config.horizon)
    return TrainingRecord(
        algorithm=config.algorithm,
        budget=n_steps * config.n_envs,
        wall_time_s=wall,
        eval_episodes=config.eval_episodes,
        eval_success_rate=rate,
        eval_mean_return=mean_ret,
        return_curve=summarise_curve(ep_steps, ep_returns),
        metrics={"exact_success_probability": exact},
    )


def evaluate_policy(
    aug: AugmentedModel,
    policy: NDArray[np.int64],
    n_episodes: int,
    horizon: int,
    rng: np.random.Generator,
) -> tuple[float, float]:
    """Sampled success rate and mean return of ``pi[s, q]`` from the model's initial cells
    (uniform where it has none), ``q0`` read; an episode ends in a terminal automaton state
    or on entering an end cell."""
    cum_p = np.cumsum(aug.P, axis=2)
    if aug.initial is None:
        s = rng.integers(aug.n_cells, size=n_episodes)
    else:
        s = rng.choice(aug.n_cells, size=n_episodes, p=aug.initial)
    q = aug.initial_q[s].copy()
    ret = np.zeros(n_episodes)
    alive = ~aug.terminal[q]
    for _ in range(horizon):
        if not alive.any():
            break
        idx = np.flatnonzero(alive)
        s2 = sample_next_cells(cum_p, s[idx], policy[s[idx], q[idx]], rng)
        q2 = aug.next_q[q[idx], s2]
        ret[idx] += aug.reward[q[idx], s2]
        s[idx], q[idx] = s2, q2
        alive[idx] = ~aug.terminal[q2] if aug.ends is None else ~(aug.terminal[q2] | aug.ends[s2])
    success = aug.accepting[q]
    return float(success.mean()), float(ret.mean())


class _ReplayRing:
    """The most recent ``capacity`` transitions (cell ids; observations filled in at the end)."""

    NAMES = ("s", "a", "r", "s2", "term", "q", "q2")

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.cols: dict[str, NDArray[Any]] = {}
        self.pos = 0
        self.n = 0

    def add(self, *cols: NDArray[Any]) -> None:
        if not self.cols:
            self.cols = {
                k: np.zeros(self.capacity, dtype=c.dtype)
                for k, c in zip(self.NAMES, cols, strict=True)
            }
        k = min(len(cols[0]), self.capacity)
        idx = (self.pos + np.arange(k)) % self.capacity
        for name, col in zip(self.NAMES, cols, strict=True):
            self.cols[name][idx] = col[-k:]
        self.pos = int((self.pos + k) % self.capacity)
        self.n = min(self.capacity, self.n + k)

    def to_replay(self, cell_obs: NDArray[np.float32]) -> Replay:
        # Oldest first: rotate the ring so that row 0 is the oldest kept transition.
        order = (
            (self.pos + np.arange(self.n)) % self.capacity
            if self.n == self.capacity
            else np.arange(self.n)
        )
        c = {k: v[order] for k, v in self.cols.items()}
        return Replay(
            obs=cell_obs[c["s"]],
            actions=c["a"].astype(np.int64),
            rewards=c["r"].astype(np.float32),
            next_obs=cell_obs[c["s2"]],
            terminated=c["term"].astype(bool),
            fspa_q=c["q"].astype(np.int64),
            fspa_next_q=c["q2"].astype(np.int64),
        )
