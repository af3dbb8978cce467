"""The reward of the FSPA-augmented MDP, assembled in one place (theory section 3).

A step ``(s, q) -> (s', q')`` earns the transition's reward ``r`` (Eq. 6.3's indicator or the
dense robustness, minus the step penalty; :mod:`skillbank.sim.transition`), plus
``terminal_bonus`` on entering a final state and minus ``trap_penalty`` on entering the trap,
plus, with :class:`PotentialShaping`, the training aid ``discount * Phi(s', q') - Phi(s, q)``
(``Phi = 0`` once the episode terminates). :class:`AugmentedReward` is the one function that
adds these up, for the step the env takes and for any step read off it (counterfactual and
relabelled transitions).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.arrays import ObservationArray
from skillbank.automata.protocol import Automaton
from skillbank.automata.shaping import Potential, ShapingPotential
from skillbank.errors import ConfigError

#: ``facts(q) -> (encoding, terminal?, accepting?)`` of an automaton state.
StateFacts = Callable[[int], tuple[Any, bool, bool]]


class PotentialShaping:
    """Potential-based reward shaping (Ng et al. 1999) with the potential of
    :mod:`skillbank.automata.shaping`: leaves the optimal policies unchanged and shifts the
    optimal critic by exactly ``-Phi(s, q)``.

    :param automaton: the task.
    :param weights: the potential's weights.
    :param discount: the learner's discount; the shaping term must use it to leave the
        learner's optimal policies unchanged.
    :param facts: the automaton states' facts (``Phi = 0`` in a terminal state).
    """

    def __init__(
        self, automaton: Automaton, weights: Potential, discount: float | None, facts: StateFacts
    ) -> None:
        if discount is None or not 0.0 <= float(discount) <= 1.0:
            raise ConfigError(f"shaping needs the learner's discount in [0, 1], got {discount}")
        self.automaton = automaton
        self.potential = ShapingPotential(automaton, weights)
        self.discount = float(discount)
        self._facts = facts

    def at(self, q_prev: int, q: int, rho_prev: float, state: ObservationArray) -> float:
        """``Phi(s, q)``; ``rho_prev = rho(s, D(q_prev))`` is reused when ``q == q_prev``."""
        if self._facts(q)[1]:
            return 0.0
        if q == q_prev:
            rho = rho_prev
        else:
            s = np.asarray(state, dtype=np.float64)[None, :]
            rho = float(self.automaton.d_robustness(np.array([q]), s)[0])
        return self.potential.from_robustness(q, rho)

    def of_state(self, q: int, state: NDArray[np.float64]) -> float:
        """``Phi(s, q)`` of a state the env did not step to (a counterfactual source)."""
        rho = float(self.automaton.d_robustness(np.array([q]), state[None, :])[0])
        return self.potential.from_robustness(q, rho)


class AugmentedReward:
    """The reward of one step of the augmented MDP (see the module docstring).

    :param facts: the automaton states' facts.
    :param terminal_bonus: added when a final (accepting, absorbing) state is entered.
    :param trap_penalty: subtracted when the trap is entered.
    :param shaping: the shaping aid, or ``None`` for the plain reward.
    """

    def __init__(
        self,
        facts: StateFacts,
        terminal_bonus: float = 0.0,
        trap_penalty: float = 0.0,
        shaping: PotentialShaping | None = None,
    ) -> None:
        self._facts = facts
        self.terminal_bonus = float(terminal_bonus)
        self.trap_penalty = float(trap_penalty)
        self.shaping = shaping

    def __call__(
        self,
        q: int,
        q_next: int,
        reward: float,
        rho: float,
        next_state: ObservationArray,
        phi: float,
        world_terminated: bool,
    ) -> tuple[float, bool, float]:
        """``(reward, terminated, Phi(s', q'))`` of the step ``q -> q_next`` into
        ``next_state``, from the transition's ``reward`` and ``rho = rho(s', D(q))``;
        ``phi = Phi(s, q)`` of the source (0 and ignored without shaping)."""
        _, done, accepted = self._facts(q_next)
        if done and q_next != q:
            reward += self.terminal_bonus if accepted else -self.trap_penalty
        terminated = bool(world_terminated) or bool(done)
        phi_next = 0.0
        if self.shaping is not None:
            phi_next = 0.0 if terminated else self.shaping.at(q, q_next, rho, next_state)
            reward += self.shaping.discount * phi_next - phi
        return reward, terminated, phi_next
