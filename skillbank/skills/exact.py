"""Exact solutions of the FSPA-augmented MDP on a world with a known model.

The augmented state is ``(s, q)`` (theory sec 3). From ``(s, q)`` under action ``a`` the world
moves to ``s' ~ P(. | s, a)``, the automaton to ``q' = step(q, s')`` and the reward is
``r(q, s') = 1(rho(s', D(q)) > 0)`` (or the dense / penalised variants of the automaton's
``reward``). Terminal automaton states (final or trap) are absorbing with value 0.

A model may also say where episodes start and end (:class:`skillbank.worlds.TabularModel`):
``initial``, the distribution of ``s_0`` (without it, uniform over cells: the grid world), and
``ends``, the cells whose entering ends the episode (``termination = "end"``): the automaton
reads such a cell, its reward is paid, and the episode is over, accepted iff ``q'`` accepts.

Everything here works for any automaton with the FSPA stepping/reward API, products included,
by tabulating ``next_q[q, s']`` and ``r[q, s']`` once over every cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from skillbank import budget
from skillbank.errors import ConfigError, ShapeError


class GridModelLike(Protocol):
    """What the solver needs of a world model (``skillbank.sim.GridModel``)."""

    @property
    def P(self) -> NDArray[np.float64]:
        """Transition probabilities ``P[s, a, s']`` over cells."""
        ...

    @property
    def cell_obs(self) -> NDArray[Any]:
        """The world observation of each cell, ``(n_cells, obs_dim)``."""
        ...


@dataclass(frozen=True)
class AugmentedModel:
    """The augmented MDP tabulated over cells and automaton states.

    ``P[s, a, s']`` the world's transitions; ``next_q[q, s']`` the automaton's step on reading
    cell ``s'``; ``reward[q, s']`` the reward of that transition; ``terminal[q]``,
    ``accepting[q]`` flags; ``initial_q[s]`` the automaton state after reading ``s_0 = s``;
    ``cell_obs[s]`` the world observation of cell ``s``; ``initial[s]`` the distribution of
    ``s_0`` (``None``: uniform) and ``ends[s']`` the cells whose entering ends the episode
    (``None``: none).
    """

    P: NDArray[np.float64]
    cell_obs: NDArray[np.float32]
    next_q: NDArray[np.int64]
    reward: NDArray[np.float64]
    terminal: NDArray[np.bool_]
    accepting: NDArray[np.bool_]
    initial_q: NDArray[np.int64]
    initial: NDArray[np.float64] | None = None
    ends: NDArray[np.bool_] | None = None

    @property
    def n_cells(self) -> int:
        """Number of grid cells (world states)."""
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of world actions."""
        return int(self.P.shape[1])

    @property
    def n_q(self) -> int:
        """Number of automaton states."""
        return int(self.next_q.shape[0])

    @cached_property
    def successors(self) -> Successors:
        """The nonzero entries of ``P`` (computed on first use)."""
        return Successors.of(self.P)

    @cached_property
    def stops(self) -> NDArray[np.bool_]:
        """``stops[q, s']``: the episode is over after reading ``s'`` in ``q`` (the automaton
        state ``q' = next_q[q, s']`` is terminal, or ``s'`` is an end cell)."""
        stops = self.terminal[self.next_q]
        if self.ends is not None:
            stops = stops | self.ends[None, :]
        return np.asarray(stops, dtype=np.bool_)

    def continuation(self, values: NDArray[np.float64], discount: float) -> NDArray[np.float64]:
        """``W[q, s'] = r(q, s') + discount * (1 - stops(q, s')) * V(s', q')``."""
        cells = np.arange(self.n_cells)[None, :]
        v_next = values[cells, self.next_q] * ~self.stops
        return self.reward + discount * v_next


@dataclass(frozen=True)
class Successors:
    """The nonzero entries of a transition tensor ``P[s, a, s']``, row by row.

    ``cell[k, s, a]`` is the ``k``-th cell reachable from ``s`` under ``a`` and ``prob[k, s, a]``
    its probability; rows with fewer successors than the widest are padded with probability 0.
    A world's cells have a few successors each, so an expectation over them is a gather of a
    few values per row rather than a dense matrix product, which is as fast on small products
    and never handed to a multithreaded BLAS (whose threads cost milliseconds per product on
    a busy machine).
    """

    cell: NDArray[np.int64]
    prob: NDArray[np.float64]

    @staticmethod
    def of(P: NDArray[Any]) -> Successors:
        """The successors of ``P``: the nonzero cells of each row, in increasing order."""
        P = np.asarray(P, dtype=np.float64)
        nonzero = P > 0
        width = max(int(nonzero.sum(axis=2).max(initial=0)), 1)
        cell = np.argsort(~nonzero, axis=2, kind="stable")[:, :, :width]
        prob = np.take_along_axis(P, cell, axis=2)
        return Successors(
            np.ascontiguousarray(cell.transpose(2, 0, 1), dtype=np.int64),
            np.ascontiguousarray(prob.transpose(2, 0, 1)),
        )

    def expect(self, w: NDArray[Any]) -> NDArray[np.float64]:
        """``E[q, s, a] = sum_s' P(s, a, s') w[q, s']`` for ``w`` of shape ``(q, s')``."""
        width, n_s, n_a = self.cell.shape
        gathered = np.take(w, self.cell.reshape(width, n_s * n_a), axis=1)  # (q, k, s a)
        gathered *= self.prob.reshape(width, n_s * n_a)
        return np.asarray(np.add.reduce(gathered, axis=1), dtype=np.float64).reshape(-1, n_s, n_a)

    def under(self, policy: NDArray[np.int64]) -> PolicySuccessors:
        """The successors of each ``(s, q)`` under the deterministic ``policy[s, q]``."""
        n_s, n_q = policy.shape
        rows = np.arange(n_s)[:, None]
        cell = self.cell[:, rows, policy]  # (k, s, q)
        # flat positions in a (q, s') array, so that each step is one gather
        flat = np.arange(n_q)[None, None, :] * self.cell.shape[1] + cell
        return PolicySuccessors(flat, self.prob[:, rows, policy])


@dataclass(frozen=True)
class PolicySuccessors:
    """:class:`Successors` of the augmented states ``(s, q)`` under one policy: ``flat[k, s, q]``
    the position of the ``k``-th successor cell in row ``q`` of a ``(q, s')`` array, and
    ``prob[k, s, q]`` its probability."""

    flat: NDArray[np.int64]
    prob: NDArray[np.float64]

    def expect(self, w: NDArray[Any]) -> NDArray[np.float64]:
        """``E[s, q] = sum_s' P(s, pi(s, q), s') w[q, s']`` for ``w`` of shape ``(q, s')``."""
        gathered = np.take(w, self.flat)  # (k, s, q)
        gathered *= self.prob
        return np.asarray(np.add.reduce(gathered, axis=0), dtype=np.float64)


def _is_accepting(automaton: Any, q: int) -> bool:
    if hasattr(automaton, "is_accepting"):
        return bool(automaton.is_accepting(q))
    return q in automaton.accepting


def augment(
    model: GridModelLike, automaton: Any, reward_mode: str = "indicator", step_penalty: float = 0.0
) -> AugmentedModel:
    """Tabulate the automaton over every cell and every (reachable) automaton state (with the
    model's ``initial`` and ``ends`` where it has them)."""
    initial, ends = getattr(model, "initial", None), getattr(model, "ends", None)
    cells = np.asarray(model.cell_obs, dtype=np.float64)
    n_cells = len(cells)
    if ends is not None and np.shape(ends) != (n_cells,):
        raise ShapeError(f"the model's ends must be a mask over its {n_cells} cells")
    initial_q = np.asarray(
        automaton.step_batch(np.full(n_cells, automaton.initial, dtype=np.int64), cells),
        dtype=np.int64,
    )
    # Discover states by closure so that lazy products (which number states as they are met)
    # are covered; ids below n_states are all included for random-reset learners.
    known = set(range(int(getattr(automaton, "n_states", 0)))) | set(initial_q.tolist())
    rows: dict[int, NDArray[np.int64]] = {}
    frontier = sorted(known)
    while frontier:
        new: list[int] = []
        for q in frontier:
            budget.check_time()
            nq = np.asarray(
                automaton.step_batch(np.full(n_cells, q, dtype=np.int64), cells), dtype=np.int64
            )
            rows[q] = nq
            new.extend(int(v) for v in set(nq.tolist()) - known)
            known.update(new)
        frontier = sorted(set(new))
    n_q = max(max(known) + 1, int(getattr(automaton, "n_states", 0)))
    next_q = np.tile(np.arange(n_q, dtype=np.int64)[:, None], (1, n_cells))
    reward = np.zeros((n_q, n_cells), dtype=np.float64)
    for q, nq in rows.items():
        next_q[q] = nq
        qs = np.full(n_cells, q, dtype=np.int64)
        reward[q] = automaton.reward(qs, cells, mode=reward_mode, step_penalty=step_penalty)
    terminal = np.array([q in rows and bool(automaton.is_terminal(q)) for q in range(n_q)])
    accepting = np.array([q in rows and _is_accepting(automaton, q) for q in range(n_q)])
    return AugmentedModel(
        P=np.asarray(model.P, dtype=np.float64),
        cell_obs=np.asarray(model.cell_obs, dtype=np.float32),
        next_q=next_q,
        reward=reward,
        terminal=terminal,
        accepting=accepting,
        initial_q=initial_q,
        initial=None if initial is None else np.asarray(initial, dtype=np.float64),
        ends=None if ends is None else np.asarray(ends, dtype=np.bool_),
    )


@dataclass(frozen=True)
class ValueIterationResult:
    """``q_table[s, q, a] = Q*(s, q, a)``; terminal ``q`` rows are 0."""

    q_table: NDArray[np.float64]
    iterations: int
    residual: float

    def values(self) -> NDArray[np.float64]:
        """``V*(s, q) = max_a Q*(s, q, a)``."""
        return np.asarray(self.q_table.max(axis=2), dtype=np.float64)


def value_iteration(
    aug: AugmentedModel, discount: float, tol: float = 1e-10, max_iterations: int = 10_000
) -> ValueIterationResult:
    """Iterate ``Q(s,q,a) = sum_s' P(s,a,s') W[q, s']`` (see :meth:`AugmentedModel.continuation`).

    A ``discount``-contraction in the sup norm; stops when an update changes Q by under ``tol``.
    """
    if not 0.0 <= discount < 1.0:
        raise ConfigError(f"value iteration needs a discount in [0, 1), got {discount}")
    q_table = np.zeros((aug.n_cells, aug.n_q, aug.n_actions))
    live = ~aug.terminal
    residual = np.inf
    successors = aug.successors
    for it in range(1, max_iterations + 1):
        budget.check_time()
        w = aug.continuation(q_table.max(axis=2), discount)
        new = successors.expect(w).transpose(1, 0, 2) * live[None, :, None]
        residual = float(np.abs(new - q_table).max())
        q_table = new
        if residual < tol:
            return ValueIterationResult(q_table, it, residual)
    return ValueIterationResult(q_table, max_iterations, residual)


def greedy_policy(q_table: NDArray[Any]) -> NDArray[np.int64]:
    """``pi(s, q) = argmax_a Q(s, q, a)`` (lowest action index on ties)."""
    return np.asarray(np.argmax(q_table, axis=2), dtype=np.int64)


def start_distribution(aug: AugmentedModel, initial: NDArray[Any] | None = None) -> NDArray[Any]:
    """The distribution of ``s_0``: ``initial`` when given, else the model's own, else uniform
    over cells."""
    if initial is None:
        initial = aug.initial
    if initial is None:
        return np.full(aug.n_cells, 1.0 / aug.n_cells)
    dist = np.asarray(initial, dtype=np.float64)
    if dist.shape != (aug.n_cells,) or np.any(dist < 0) or not np.isclose(dist.sum(), 1.0):
        raise ShapeError(f"initial must be a distribution over {aug.n_cells} cells")
    return dist


def _check_policy(aug: AugmentedModel, policy: NDArray[Any]) -> NDArray[np.int64]:
    pol = np.asarray(policy, dtype=np.int64)
    if pol.shape != (aug.n_cells, aug.n_q):
        raise ShapeError(f"policy must have shape ({aug.n_cells}, {aug.n_q}), got {pol.shape}")
    if pol.min() < 0 or pol.max() >= aug.n_actions:
        raise ShapeError(f"policy actions must lie in 0..{aug.n_actions - 1}")
    return pol


def _success_values(
    aug: AugmentedModel, horizon: int, policy: NDArray[np.int64] | None
) -> NDArray[np.float64]:
    """``V_0(s, q)``: probability of acceptance within ``horizon`` steps (policy or optimal).

    ``V_H(s, q) = accepting(q)``; ``V_t(s, q) = [max_a] sum_s' P(s, a, s') W_{t+1}(q, s')`` with
    ``W(q, s') = accepting(q')`` when the episode stops there (``q'`` terminal or ``s'`` an end
    cell), else ``V_{t+1}(s', q')``.
    """
    return _success_values_at(aug, (horizon,), policy)[0]


def _success_values_at(
    aug: AugmentedModel, horizons: Sequence[int], policy: NDArray[np.int64] | None
) -> list[NDArray[np.float64]]:
    """:func:`_success_values` for several horizons in one backward pass: the recursion is
    the same at every step, so the values within ``k`` steps are its ``k``-th iterate (and
    once an iterate repeats the previous one exactly, so do all later ones)."""
    cells = np.arange(aug.n_cells)[None, :]
    values = np.tile(aug.accepting.astype(np.float64)[None, :], (aug.n_cells, 1))
    term_next = aug.stops
    acc_next = aug.accepting[aug.next_q].astype(np.float64)
    # expectations over each cell's few successors (:class:`Successors`)
    successors = aug.successors
    under = None if policy is None else successors.under(policy)
    wanted = {int(h) for h in horizons}
    found = {0: values} if 0 in wanted else {}
    for step in range(1, max(wanted, default=0) + 1):
        budget.check_time()
        w = np.where(term_next, acc_next, values[cells, aug.next_q])  # (q, t)
        # (s, q): the best action's expectation, or the policy's
        new = successors.expect(w).max(axis=2).T if under is None else under.expect(w)
        if np.array_equal(new, values):
            # a fixed point of the recursion: every later step gives these very values
            found.update((h, values) for h in wanted if h >= step)
            break
        values = new
        if step in wanted:
            found[step] = values
    return [found[int(h)] for h in horizons]


def _start_value(aug: AugmentedModel, values: NDArray[Any], initial: NDArray[Any] | None) -> float:
    dist = start_distribution(aug, initial)
    q0 = aug.initial_q
    start = np.where(aug.terminal[q0], aug.accepting[q0], values[np.arange(aug.n_cells), q0])
    return float(dist @ start)


def success_probability(
    policy: NDArray[Any], aug: AugmentedModel, horizon: int, initial: NDArray[Any] | None = None
) -> float:
    """Exact ``P(accepted within horizon)`` of a deterministic policy ``pi[s, q]``.

    ``s_0 ~ initial`` (by default the model's own, else uniform over cells),
    ``q_0 = step(q_init, s_0)``; by backward dynamic programming over the horizon, no sampling.
    """
    return _start_value(aug, _success_values(aug, horizon, _check_policy(aug, policy)), initial)


def optimal_success_probability(
    aug: AugmentedModel, horizon: int, initial: NDArray[Any] | None = None
) -> float:
    """``max_pi P(accepted within horizon)`` over all (time-dependent) policies."""
    return _start_value(aug, _success_values(aug, horizon, None), initial)


def success_probabilities(
    policy: NDArray[Any] | None,
    aug: AugmentedModel,
    horizons: Sequence[int],
    initial: NDArray[Any] | None = None,
) -> list[float]:
    """:func:`success_probability` (or, with ``policy=None``, the optimal one) within each of
    ``horizons`` steps, from one backward pass."""
    pol = None if policy is None else _check_policy(aug, policy)
    return [_start_value(aug, v, initial) for v in _success_values_at(aug, horizons, pol)]


def success_values(
    aug: AugmentedModel, horizon: int, policy: NDArray[Any] | None = None
) -> NDArray[np.float64]:
    """Per augmented state ``(s, q)``: the success probability within ``horizon`` steps."""
    pol = None if policy is None else _check_policy(aug, policy)
    return _success_values(aug, horizon, pol)


def state_visitation(
    policy: NDArray[Any], aug: AugmentedModel, horizon: int, initial: NDArray[Any] | None = None
) -> NDArray[np.float64]:
    """Expected number of visits to each ``(s, q)`` in ``horizon`` steps, by forward DP.

    Terminal states and end cells count once on arrival (the episode stops there).
    """
    pol = _check_policy(aug, policy)
    dist = start_distribution(aug, initial)
    mass = np.zeros((aug.n_cells, aug.n_q))
    np.add.at(mass, (np.arange(aug.n_cells), aug.initial_q), dist)
    visits = mass.copy()
    p_pi = aug.P[np.arange(aug.n_cells)[:, None], pol]  # (s, q, s')
    for _ in range(horizon):
        budget.check_time()
        live = mass * ~aug.terminal[None, :]
        moved = np.einsum("sq,sqt->qt", live, p_pi)  # mass at (q, s') before the automaton steps
        mass = np.zeros_like(mass)
        np.add.at(
            mass, (np.tile(np.arange(aug.n_cells), aug.n_q), aug.next_q.ravel()), moved.ravel()
        )
        visits += mass
        if aug.ends is not None:
            mass[aug.ends] = 0.0  # entered an end cell: counted, and the episode is over
    return visits


def greedy_policy_of(critic: Any, cell_obs: NDArray[np.float32], n_q: int) -> NDArray[np.int64]:
    """``pi[s, q] = argmax_a Q(cell_obs[s], q, a)`` of a discrete critic over every cell."""
    n_cells = len(cell_obs)
    obs = np.repeat(cell_obs, n_q, axis=0)
    qs = np.tile(np.arange(n_q), n_cells)
    values = critic.q_values(obs, qs)
    return np.asarray(values.argmax(axis=1).reshape(n_cells, n_q), dtype=np.int64)
