"""The zero-shot composed policy on the library side (theory sec. 4, extraction).

:class:`GPIPolicy` acts on product states with the search of :mod:`skillbank.runtime.gpi`:
candidates from each relevant component's own actor at its own automaton state, scored by the
:class:`~skillbank.compose.critic.ComposedCritic`. No training and no environment step. The
downloaded runtime runs the same search on the critics and actors its bundle carries; both choose
the same actions (a test checks it). Actor extraction uses it as the teacher it distils first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.arrays import Float64Array
from skillbank.compose.critic import ComposedCritic
from skillbank.errors import ConfigError
from skillbank.runtime.gpi import GPIConfig, gpi_actions, noise_table
from skillbank.skills.actors import Actor


class GPIPolicy:
    """``pi(s, q) = argmax`` over candidate actions of the composed ``Q(s, a, q)``."""

    def __init__(
        self,
        critic: ComposedCritic,
        actors: Sequence[Actor | None],
        action_low: Sequence[float],
        action_high: Sequence[float],
        config: GPIConfig | None = None,
    ) -> None:
        if critic.discrete:
            raise ConfigError("discrete critics need no search: use the greedy policy")
        if len(actors) != len(critic.critics):
            raise ConfigError(f"{len(actors)} actors for {len(critic.critics)} components")
        missing = [i for i, a in enumerate(actors) if a is None]
        if missing:
            raise ConfigError(f"zero-shot composition needs every skill's actor; {missing} lack it")
        self.critic = critic
        self.actors: tuple[Actor, ...] = tuple(a for a in actors if a is not None)
        self.config = config or GPIConfig()
        self.low = np.asarray(action_low, dtype=np.float64)
        self.high = np.asarray(action_high, dtype=np.float64)
        self.table = noise_table(self.config, len(self.low))

    def act(self, obs: NDArray[Any], qs: NDArray[Any]) -> Float64Array:
        """Actions ``(n, A)`` for observations ``(n, dim)`` at product states ``(n,)``."""
        states = np.asarray(obs, dtype=np.float64)
        q_arr = np.asarray(qs, dtype=np.int64)
        tuples, relevant = self.critic.components_of(q_arr)
        proposals = np.stack(
            [a.act(states.astype(np.float32), tuples[:, i]) for i, a in enumerate(self.actors)],
            axis=1,
        ).astype(np.float64)

        def score(rows: NDArray[np.int64], actions: Float64Array) -> Float64Array:
            return self.critic.q_values(states[rows], q_arr[rows], actions)

        return gpi_actions(proposals, relevant, score, self.low, self.high, self.config, self.table)
