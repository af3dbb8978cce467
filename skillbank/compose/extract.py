"""Policy extraction from a frozen composed critic (the thesis' Algorithm 3, step 6).

Discrete worlds need no training: the policy is ``argmax_a Q(s, a, q)``
(:meth:`ComposedCritic.greedy_actions`). Continuous worlds train an actor against the frozen
composed critic, with no new exploration: observations come from the union of the operands'
replay buffers, each paired with a product state drawn uniformly from the reachable
non-terminal ones. Two objectives:

    ddpg:  minimise  -Q(s, pi(s, q), q)                           (Lillicrap et al. 2015)
    sac:   minimise  E_a~pi [ c log pi(a | s, q) - Q(s, a, q) ]    (Haarnoja et al. 2018)

The actor reads ``obs ++ encode(q)`` (the concatenated one-hots of the component states).

With a ``teacher`` (the zero-shot policy of :mod:`skillbank.compose.gpi`) and
``distill_updates > 0``, the actor first imitates the teacher's actions on a fixed set of
(observation, product state) pairs drawn the same way (mean squared error of the deterministic
action), then ascends the critic from there: a warm start, not a different objective.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Protocol

import numpy as np
import torch
from numpy.typing import NDArray

from skillbank.compose.critic import ComposedCritic
from skillbank.errors import ConfigError
from skillbank.skills.actors import DeterministicActor, GaussianActor

ProgressFn = Callable[[float, str], None]
#: Called at every report point with the updates done so far and the actor (in eval mode).
CheckpointFn = Callable[[int, "DeterministicActor | GaussianActor"], None]
OBJECTIVES = ("ddpg", "sac")


@dataclass(frozen=True)
class ExtractionConfig:
    """:param updates: actor gradient steps (the thesis used 40K).
    :param objective: ``"ddpg"`` (deterministic actor) or ``"sac"`` (squashed Gaussian).
    :param entropy_coef: SAC's temperature ``c``.
    """

    updates: int = 40_000
    objective: str = "ddpg"
    batch_size: int = 256
    learning_rate: float = 1e-3
    hidden: tuple[int, ...] = (300, 200, 100)
    entropy_coef: float = 0.01
    seed: int = 0
    threads: int = 1
    distill_updates: int = 0
    distill_pairs: int = 8192

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ConfigError(f"unknown extraction objective {self.objective!r} ({OBJECTIVES})")
        if self.updates < 0 or self.batch_size < 1 or not self.learning_rate > 0:
            raise ConfigError("extraction needs updates >= 0, batch_size >= 1, learning_rate > 0")
        if self.distill_updates < 0 or self.distill_pairs < 1:
            raise ConfigError("extraction needs distill_updates >= 0 and distill_pairs >= 1")


class Teacher(Protocol):
    """What distillation imitates: actions at observations and product states."""

    def act(self, obs: NDArray[Any], qs: NDArray[Any]) -> NDArray[Any]:
        """Actions ``(n, action_dim)`` at observations ``(n, obs_dim)`` in product states ``qs``."""
        ...


@dataclass(frozen=True)
class ExtractionRecord:
    """What an extraction did: its updates, speed, and ``mean Q(s, pi(s, q), q)`` at each report."""

    updates: int
    objective: str
    final_q: float | None
    q_history: tuple[float, ...]
    updates_per_second: float
    wall_time_s: float
    n_observations: int
    n_product_states: int
    distill_updates: int = 0
    distill_wall_time_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The record as JSON-ready fields (``q_history`` a list)."""
        out = asdict(self)
        out["q_history"] = list(self.q_history)
        return out


def _sac_sample(actor: GaussianActor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A reparameterised squashed-Gaussian action in world units and its log-probability."""
    latent = actor.latent(x)
    mean, log_std = actor.mu(latent), actor.log_std(latent).clamp(-20.0, 2.0)
    noise = torch.randn_like(mean)
    pre = mean + noise * log_std.exp()
    unit = torch.tanh(pre)
    logp = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(dim=1)
    logp = logp - torch.log(1.0 - unit.pow(2) + 1e-6).sum(dim=1)
    low, high = torch.from_numpy(actor.action_low), torch.from_numpy(actor.action_high)
    return low + 0.5 * (unit + 1.0) * (high - low), logp


def _freeze(critic: ComposedCritic) -> None:
    """The composed critic is frozen: no gradient is kept for its parameters."""
    for component in critic.critics:
        for value in vars(component).values():
            if isinstance(value, torch.nn.Module):
                value.requires_grad_(False)


def extract_actor(
    critic: ComposedCritic,
    observations: NDArray[Any],
    action_low: Sequence[float],
    action_high: Sequence[float],
    config: ExtractionConfig,
    progress: ProgressFn | None = None,
    checkpoint: CheckpointFn | None = None,
    teacher: Teacher | None = None,
    checkpoint_at: Sequence[int] = (),
) -> tuple[DeterministicActor | GaussianActor, ExtractionRecord]:
    """Train an actor to ascend the frozen composed critic; returns it and its record.

    ``checkpoint`` (for learning curves) sees the actor before the first ascent update (after
    distillation) and after the updates listed in ``checkpoint_at``, or, when that is empty,
    at each of 20 report points.
    """
    if critic.discrete:
        raise ConfigError("discrete critics need no actor: use the greedy policy")
    states = np.array(critic.product.non_terminal_states(), dtype=np.int64)
    if len(states) == 0 or len(observations) == 0:
        raise ConfigError("extraction needs replay observations and a non-terminal product state")
    _freeze(critic)
    threads = torch.get_num_threads()
    # Small networks: one thread each is fastest, and workers share the machine's cores.
    torch.set_num_threads(config.threads)
    try:
        return _train(
            critic,
            states,
            observations,
            action_low,
            action_high,
            config,
            progress,
            checkpoint,
            teacher,
            frozenset(checkpoint_at),
        )
    finally:
        torch.set_num_threads(threads)


def _train(
    critic: ComposedCritic,
    states: NDArray[np.int64],
    observations: NDArray[Any],
    action_low: Sequence[float],
    action_high: Sequence[float],
    config: ExtractionConfig,
    progress: ProgressFn | None,
    checkpoint: CheckpointFn | None,
    teacher: Teacher | None = None,
    checkpoint_at: frozenset[int] = frozenset(),
) -> tuple[DeterministicActor | GaussianActor, ExtractionRecord]:
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    obs_all = torch.from_numpy(np.asarray(observations, dtype=np.float32))
    actor = _new_actor(critic, obs_all.shape[1], action_low, action_high, config)
    modules = _trainable(actor)
    params = [p for m in modules for p in m.parameters()]
    for m in modules:
        m.train()
    optimiser = torch.optim.Adam(params, lr=config.learning_rate)
    distill_start = time.perf_counter()
    if teacher is not None and config.distill_updates > 0:
        _distill(actor, params, critic, states, obs_all, teacher, config, rng)
    distill_wall = time.perf_counter() - distill_start
    if checkpoint is not None:
        _checkpoint_in_eval(checkpoint, 0, actor, modules)
    start, history = time.perf_counter(), []
    report_every = max(1, config.updates // 20)
    for step in range(config.updates):
        obs = obs_all[torch.from_numpy(rng.integers(0, len(obs_all), config.batch_size))]
        qs = states[rng.integers(0, len(states), config.batch_size)]
        loss, q_value = _ascent_loss(actor, critic, obs, qs, config.entropy_coef)
        optimiser.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        optimiser.step()
        report = (step + 1) % report_every == 0 or step + 1 == config.updates
        if report:
            history.append(float(q_value.mean().detach()))
            if progress is not None:
                progress((step + 1) / config.updates, f"extraction {step + 1}/{config.updates}")
        wanted = step + 1 in checkpoint_at or (report and not checkpoint_at)
        if checkpoint is not None and wanted:
            _checkpoint_in_eval(checkpoint, step + 1, actor, modules)
    for m in modules:
        m.eval()
    wall = time.perf_counter() - start
    record = ExtractionRecord(
        updates=config.updates,
        objective=config.objective,
        final_q=history[-1] if history else None,
        q_history=tuple(history),
        updates_per_second=config.updates / wall if wall > 0 else 0.0,
        wall_time_s=wall,
        n_observations=len(obs_all),
        n_product_states=len(states),
        distill_updates=config.distill_updates if teacher is not None else 0,
        distill_wall_time_s=distill_wall,
    )
    return actor, record


def _new_actor(
    critic: ComposedCritic,
    obs_dim: int,
    action_low: Sequence[float],
    action_high: Sequence[float],
    config: ExtractionConfig,
) -> DeterministicActor | GaussianActor:
    """A fresh actor of the objective's kind reading ``obs ++ encode(q)``."""
    cls = DeterministicActor if config.objective == "ddpg" else GaussianActor
    return cls(
        obs_dim,
        critic.product.encoding_dim,
        len(action_low),
        list(config.hidden),
        np.asarray(action_low, dtype=np.float32),
        np.asarray(action_high, dtype=np.float32),
    )


def _trainable(actor: DeterministicActor | GaussianActor) -> list[torch.nn.Module]:
    """The actor's modules that extraction trains."""
    if isinstance(actor, DeterministicActor):
        return [actor.mu]
    return [actor.latent, actor.mu, actor.log_std]


def _checkpoint_in_eval(
    checkpoint: CheckpointFn,
    updates: int,
    actor: DeterministicActor | GaussianActor,
    modules: list[torch.nn.Module],
) -> None:
    """Hand the actor to ``checkpoint`` in eval mode, then put it back in training mode."""
    for m in modules:
        m.eval()
    checkpoint(updates, actor)
    for m in modules:
        m.train()


def _ascent_loss(
    actor: DeterministicActor | GaussianActor,
    critic: ComposedCritic,
    obs: torch.Tensor,
    qs: NDArray[np.int64],
    entropy_coef: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The objective's loss on a batch, and ``Q(s, a, q)`` at the actor's actions.

    ddpg: ``-mean Q(s, pi(s, q), q)``; sac: ``mean(c log pi(a | s, q) - Q(s, a, q))`` with
    ``a`` a reparameterised sample.
    """
    x = torch.cat([obs, torch.from_numpy(critic.product.encode(qs))], dim=1)
    if isinstance(actor, DeterministicActor):
        q_value = critic.torch_q(obs, qs, actor.torch_act(x))
        return -q_value.mean(), q_value
    action, logp = _sac_sample(actor, x)
    q_value = critic.torch_q(obs, qs, action)
    return (entropy_coef * logp - q_value).mean(), q_value


def _distill(
    actor: DeterministicActor | GaussianActor,
    params: list[torch.nn.Parameter],
    critic: ComposedCritic,
    states: NDArray[np.int64],
    obs_all: torch.Tensor,
    teacher: Teacher,
    config: ExtractionConfig,
    rng: np.random.Generator,
) -> None:
    """Fit the actor's deterministic action to the teacher's on fixed (obs, q) pairs."""
    n = config.distill_pairs
    obs = obs_all[torch.from_numpy(rng.integers(0, len(obs_all), n))]
    qs = states[rng.integers(0, len(states), n)]
    targets = torch.from_numpy(
        np.concatenate(
            [
                np.asarray(teacher.act(obs[i : i + 512].numpy(), qs[i : i + 512]))
                for i in range(0, n, 512)
            ]
        ).astype(np.float32)
    )
    x_all = torch.cat([obs, torch.from_numpy(critic.product.encode(qs))], dim=1)
    scale = torch.from_numpy((actor.action_high - actor.action_low) / 2.0)
    optimiser = torch.optim.Adam(params, lr=config.learning_rate)
    for _ in range(config.distill_updates):
        batch = torch.from_numpy(rng.integers(0, n, config.batch_size))
        loss = ((actor.torch_act(x_all[batch]) - targets[batch]) / scale).pow(2).mean()
        optimiser.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        optimiser.step()
