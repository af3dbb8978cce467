"""The critic of a skill trained with a shaped reward, read back as the task reward's critic.

A learner on the shaped MDP (:mod:`skillbank.automata.shaping`) estimates ``Q_shaped = Q - Phi``.
:class:`ShapedCritic` stores those weights unchanged (``arch`` and ``state_dict`` are the inner
critic's, so the bundle holds exactly what was learned) and answers ``q_values`` with
``Q_shaped + Phi``: every consumer (composition's max, extraction, validation) sees values of
the task reward, comparable with skills trained without shaping. The potential is rebuilt from
the skill's FSPA and its training config, both stored in the bundle.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from skillbank.arrays import Float32Array
from skillbank.automata.shaping import Potential, ShapingPotential
from skillbank.errors import ShapeError
from skillbank.skills.critics import Critic
from skillbank.skills.record import Replay


class ShapedCritic:
    """``Q(s, q, a) = Q_shaped(s, q, a) + Phi(s, q)`` over an inner critic."""

    def __init__(self, inner: Critic, automaton: Any, weights: Potential) -> None:
        self.inner = inner
        self.potential = ShapingPotential(automaton, weights)

    @property
    def kind(self) -> str:
        """The inner critic's kind (the bundle stores the inner critic)."""
        return self.inner.kind

    @property
    def discrete(self) -> bool:
        """Whether the inner critic returns every action's value."""
        return self.inner.discrete

    def arch(self) -> dict[str, Any]:
        """The inner critic's architecture, unchanged."""
        return self.inner.arch()

    def state_dict(self) -> dict[str, Float32Array]:
        """The inner critic's arrays: the ``Q_shaped`` weights as learned."""
        return self.inner.state_dict()

    @property
    def n_fspa_states(self) -> int:
        """Automaton states of the inner critic's one-hot input."""
        return int(self.inner.arch()["n_fspa_states"])

    def torch_q(self, x: torch.Tensor, *actions: torch.Tensor) -> torch.Tensor:
        """The inner critic's differentiable values of ``x = obs ++ one_hot(q)`` plus
        ``Phi(obs, q)``, a constant in the actions (policy extraction ascends this)."""
        inner_q = getattr(self.inner, "torch_q", None)
        if inner_q is None:
            raise ShapeError(f"critic of kind {self.inner.kind!r} is not differentiable")
        values: torch.Tensor = inner_q(x, *actions)
        n_q = self.n_fspa_states
        with torch.no_grad():
            raw = x.detach().to(torch.float64).numpy()
            qs = np.argmax(raw[:, -n_q:], axis=1)
            phi = torch.from_numpy(self.potential(qs, raw[:, :-n_q])).to(values.dtype)
        return values + (phi[:, None] if values.dim() == 2 else phi)  # all actions, or given

    def q_values(
        self, obs: NDArray[Any], q: NDArray[Any], actions: NDArray[Any] | None = None
    ) -> NDArray[np.float64]:
        """The task reward's values: the inner critic's plus ``Phi(obs, q)``."""
        values = self.inner.q_values(obs, q, actions)
        states = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        qs = np.atleast_1d(np.asarray(q, dtype=np.int64))
        if len(states) != len(qs):
            raise ShapeError(f"{len(states)} observations but {len(qs)} automaton states")
        phi = self.potential(qs, states)
        out: NDArray[np.float64] = values + (phi[:, None] if values.ndim == 2 else phi)
        return out


def shaped_critic(critic: Critic, automaton: Any, config: Any) -> Critic:
    """The task reward's critic of a skill: ``critic`` itself, or ``Q_shaped + Phi`` when its
    training config (any config with a ``potential()``) asked for shaping."""
    potential = getattr(config, "potential", None)
    weights = potential() if potential is not None else None
    return critic if weights is None else ShapedCritic(critic, automaton, weights)


def task_rewards(replay: Replay, automaton: Any, config: Any) -> Replay:
    """Replay rewards with the shaping term taken out again: a skill's replay always holds the
    task reward (theory sec. 3), whatever the learner was fed."""
    weights = config.potential()
    if weights is None or len(replay.rewards) == 0:
        return replay
    phi = ShapingPotential(automaton, weights)
    before = phi(replay.fspa_q, replay.obs.astype(np.float64))
    after = phi(replay.fspa_next_q, replay.next_obs.astype(np.float64)) * ~replay.terminated
    rewards = replay.rewards.astype(np.float64) - config.discount * after + before
    return dataclasses.replace(replay, rewards=rewards.astype(np.float32))
