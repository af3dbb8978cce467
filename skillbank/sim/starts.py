"""Where the episodes of the FSPA-augmented env start: the training aids that move the start.

Two hooks, one concern each, that :class:`skillbank.sim.FSPAEnv` calls on every start it draws:

* an automaton start, the state ``q'`` the automaton is in before it reads ``s_0``:
  :class:`InitialAutomatonStart` (the task as posed) or :class:`RandomAutomatonStart` (a
  uniformly drawn non-terminal state, exactly as if a prefix leading to ``q'`` had been seen);
* optionally :class:`CurriculumStarts`, the reverse curriculum's world starts near the states
  that make automaton progress (:class:`ReverseCurriculum`).

Both draw from the env's random generator, in that order, so a seed fixes every start.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from skillbank.automata.protocol import Automaton
from skillbank.errors import ConfigError


@dataclass(frozen=True)
class ReverseCurriculum:
    """Start episodes near the states that make automaton progress, farther away as training
    goes on (the thesis' reverse curriculum, after Florensa et al. 2017).

    The start radius grows linearly from ``initial_radius`` to ``final_radius`` over
    ``widen_episodes`` episodes (``radius(e) = r0 + (r1 - r0) min(1, e / widen_episodes)``), in
    the world's own unit: Manhattan cells in the grid world, metres of end-effector distance in
    the plates worlds. With probability ``1 - probability`` an episode starts normally.
    Episodes are counted per env instance (per worker under a vector env); the wrapper's
    :meth:`FSPAEnv.set_curriculum_episode` sets the count from outside.
    """

    initial_radius: float = 1.0
    final_radius: float = 10.0
    widen_episodes: int = 500
    probability: float = 1.0

    def __post_init__(self) -> None:
        if self.initial_radius < 0 or self.final_radius < self.initial_radius:
            raise ConfigError("need 0 <= initial_radius <= final_radius")
        if self.widen_episodes < 1 or not 0.0 <= self.probability <= 1.0:
            raise ConfigError("need widen_episodes >= 1 and probability in [0, 1]")

    def radius(self, episode: int) -> float:
        """The start radius of episode number ``episode`` (0-based)."""
        frac = min(1.0, max(0, episode) / self.widen_episodes)
        return self.initial_radius + (self.final_radius - self.initial_radius) * frac


class AutomatonStart(Protocol):
    """The automaton state an episode starts from, before the automaton reads ``s_0``."""

    def draw(self, rng: np.random.Generator) -> int:
        """The start state of the next episode, drawn with ``rng`` if at all."""
        ...


class InitialAutomatonStart:
    """The automaton's initial state (draws nothing from ``rng``)."""

    def __init__(self, automaton: Automaton) -> None:
        self.initial = int(automaton.initial)

    def draw(self, rng: np.random.Generator) -> int:
        """The initial state, always."""
        return self.initial


class RandomAutomatonStart:
    """A uniformly drawn non-terminal automaton state (``random_automaton_reset``).

    >>> from skillbank.automata import to_fspa
    >>> from skillbank.sim import world_signature
    >>> from skillbank.spec import parse
    >>> sig = world_signature("grid")
    >>> start = RandomAutomatonStart(to_fspa(parse("F(r & F g)", sig), sig))
    >>> rng = np.random.default_rng(0)
    >>> sorted({start.draw(rng) for _ in range(50)}) == sorted(start.states)
    True
    """

    def __init__(self, automaton: Automaton) -> None:
        self.states = [int(q) for q in automaton.non_terminal_states()]

    def draw(self, rng: np.random.Generator) -> int:
        """One of the non-terminal states, uniformly (one draw from ``rng``)."""
        return self.states[int(rng.integers(len(self.states)))]


class CurriculumStarts:
    """The reverse curriculum as a start hook: with the curriculum's probability, asks the world
    to start within the current radius of the states where ``D(q')`` holds, and counts episodes.

    A start it placed that already made its progress (``q_0 != q'``) teaches nothing:
    :meth:`redraw` says to draw again, like a start decided by ``s_0``.
    """

    def __init__(self, automaton: Automaton, curriculum: ReverseCurriculum) -> None:
        self.automaton = automaton
        self.curriculum = curriculum
        self.episode = 0

    def options(
        self, q_pre: int, options: dict[str, Any] | None, rng: np.random.Generator
    ) -> tuple[dict[str, Any], bool]:
        """The world's reset options for a start in automaton state ``q_pre``, and whether the
        curriculum placed this start (the caller's own ``start_near`` wins)."""
        opts = dict(options or {})
        if rng.random() >= self.curriculum.probability:
            return opts, False
        automaton = self.automaton

        def makes_progress(states: NDArray[np.float64]) -> NDArray[np.bool_]:
            qs = np.full(len(states), q_pre, dtype=np.int64)
            return np.asarray(automaton.d_robustness(qs, states) > 0.0)

        placed = "start_near" not in opts
        opts.setdefault("start_near", makes_progress)
        opts.setdefault("start_radius", self.curriculum.radius(self.episode))
        return opts, placed

    @staticmethod
    def redraw(q_pre: int, q0: int) -> bool:
        """Whether a placed start whose automaton went from ``q_pre`` to ``q0`` is redrawn."""
        return q0 != q_pre
