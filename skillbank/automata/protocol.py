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
    def initial(self) -> int: ...

    @property
    def n_states(self) -> int:
        """States known (for a lazy product: materialised so far)."""
        ...

    @property
    def encoding_dim(self) -> int: ...

    def step(self, q: int, state: object) -> int: ...

    def step_batch(self, qs: object, states: object) -> NDArray[np.int64]: ...

    def is_terminal(self, q: int) -> bool: ...

    def is_accepting(self, q: int) -> bool: ...

    def is_final(self, q: int) -> bool: ...

    def is_trap(self, q: int) -> bool: ...

    def non_terminal_states(self) -> tuple[int, ...]: ...

    def d_robustness(
        self, qs: object, states: object, actionable_only: bool = True
    ) -> NDArray[np.float64]: ...

    def reward(
        self, qs: object, next_states: object, mode: str = "indicator", step_penalty: float = 0.0
    ) -> NDArray[np.float64]: ...

    def encode(self, qs: object) -> NDArray[np.float32]: ...
