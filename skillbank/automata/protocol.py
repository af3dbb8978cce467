"""The interface that single FSPAs and product FSPAs share (used by the sim wrapper and compose)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


@runtime_checkable
class Automaton(Protocol):
    """A deterministic automaton over MDP states with docs/theory.md's rewards.

    States are ints; ``initial`` is the state before reading ``s_0``.
    """

    @property
    def initial(self) -> int:
        """The state before reading ``s_0`` (0 for every automaton here)."""
        ...

    @property
    def n_states(self) -> int:
        """States known (for a lazy product: materialised so far)."""
        ...

    @property
    def encoding_dim(self) -> int:
        """Length of the vectors :meth:`encode` returns."""
        ...

    def step(self, q: int, state: object) -> int:
        """The state after reading one MDP state ``(dim,)`` from ``q``."""
        ...

    def step_batch(self, qs: object, states: object) -> NDArray[np.int64]:
        """Vectorised :meth:`step`: ``qs (n,)`` and ``states (n, dim)`` -> ``(n,)``."""
        ...

    def is_terminal(self, q: int) -> bool:
        """Final or trap: the episode may stop at ``q``."""
        ...

    def is_accepting(self, q: int) -> bool:
        """Whether a trace ending in ``q`` satisfies the task."""
        ...

    def is_final(self, q: int) -> bool:
        """Accepting and unable to leave acceptance: the task is done at ``q``."""
        ...

    def is_trap(self, q: int) -> bool:
        """Whether acceptance is unreachable from ``q``."""
        ...

    def non_terminal_states(self) -> tuple[int, ...]:
        """The states that are neither final nor traps, ascending."""
        ...

    def d_robustness(
        self, qs: object, states: object, actionable_only: bool = True
    ) -> NDArray[np.float64]:
        """``rho(s, D(q)) = max_i min_j rho(s, l_ij)`` per row; ``-inf`` where ``D(q)`` is empty.

        With ``actionable_only`` (the reward's form) non-actionable literals gate their clause
        instead of entering the min, and a clause with no actionable literal is dropped
        (theory sec. 3).
        """
        ...

    def reward(
        self, qs: object, next_states: object, mode: str = "indicator", step_penalty: float = 0.0
    ) -> NDArray[np.float64]:
        """theory sec. 3: ``1(rho(s', D(q)) > 0)`` (``"indicator"``) or ``rho(s', D(q))``
        (``"dense"``), minus ``step_penalty``; ``0 - step_penalty`` where ``D(q)`` is empty.
        """
        ...

    def encode(self, qs: object) -> NDArray[np.float32]:
        """The learner's view of automaton states: ``(n,) -> (n, encoding_dim)`` float32."""
        ...
