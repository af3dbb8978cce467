"""Potential-based shaping of the augmented MDP's reward (Ng, Harada and Russell 1999).

The automaton reward of theory sec. 3 is sparse: it pays only on the step that makes automaton
progress. Shaping adds ``F = discount * Phi(s', q') - Phi(s, q)`` to it, with ``Phi = 0`` on
terminal (final or trap) states, for the potential

    Phi(s, q) = -hop_weight * hops(q) + distance_weight * clip(rho(s, D(q)), -clip, 0)

where ``hops(q)`` is the fewest positive actionable literals that must still come true, along
any path of the automaton, before an accepting state (:func:`progress_hops`), and ``rho(s,
D(q))`` the gated robustness of the progress condition (``-clip`` where ``D(q)`` has no clause).
The first term pays for progress, the second for moving towards it.

Because ``F`` telescopes along every trajectory, the shaped MDP has the same optimal policies
and its optimal critic is ``Q_shaped(s, q, a) = Q(s, q, a) - Phi(s, q)`` exactly, for any
potential that is 0 on terminal states. A skill trained with shaping therefore keeps the
unshaped critic available, ``Q = Q_shaped + Phi``, which is what composition needs (the max of
the components' Q-functions compares values of the *same* reward).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from skillbank.acceptance import Acceptance
from skillbank.arrays import Float64Array as FloatArray
from skillbank.automata.fspa import FSPA
from skillbank.errors import AutomatonError, ConfigError


@dataclass(frozen=True)
class Potential:
    """The shaping potential's weights (see the module docstring).

    :param hop_weight: value of one literal of remaining progress.
    :param distance_weight: value of one unit of robustness towards the next progress.
    :param clip: robustness below ``-clip`` counts as ``-clip`` (bounds the potential).
    """

    hop_weight: float = 1.0
    distance_weight: float = 1.0
    clip: float = 1.0

    def __post_init__(self) -> None:
        for name in ("hop_weight", "distance_weight", "clip"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0.0:
                raise ConfigError(f"shaping {name} must be a finite number >= 0, got {value}")


def progress_hops(automaton: Any) -> FloatArray:
    """Per automaton state, the fewest positive actionable literals still to satisfy.

    For an FSPA: a shortest path to an accepting state where an edge costs the fewest positive
    actionable literals of any clause of its guard (an edge the environment alone can take costs
    0); ``inf`` where no accepting state is reachable (the trap). For a product: the components'
    hops combined through the acceptance formula (sum under ``and``, min under ``or``), over the
    states the product has numbered so far.
    """
    measure = _HopMeasure(automaton)
    return np.array([measure(q) for q in range(int(automaton.n_states))], dtype=np.float64)


class _HopMeasure:
    """``hops(q)`` on demand (a lazy product numbers its states as they are met)."""

    def __init__(self, automaton: Any) -> None:
        self.automaton = automaton
        self._cache: dict[int, float] = {}
        if isinstance(automaton, FSPA):
            self._components: list[FloatArray] | None = None
            self._cache = dict(enumerate(_fspa_hops(automaton).tolist()))
            return
        components = getattr(automaton, "components", None)
        acceptance = getattr(automaton, "acceptance", None)
        if components is None or not isinstance(acceptance, Acceptance):
            raise AutomatonError(f"no progress measure for {type(automaton).__name__}")
        self._acceptance = acceptance
        self._components = [_fspa_hops(c) for c in components]

    def __call__(self, q: int) -> float:
        value = self._cache.get(q)
        if value is None:
            if self._components is None:
                raise AutomatonError(f"automaton state {q} out of range")
            states = self.automaton.component_states(q)
            parts = [h[s] for h, s in zip(self._components, states, strict=True)]
            value = _combine(self._acceptance, parts)
            self._cache[q] = value
        return value


def _fspa_hops(fspa: FSPA) -> FloatArray:
    n = fspa.n_states
    hops = np.full(n, np.inf)
    into: dict[int, list[tuple[int, int]]] = {}
    for edge in fspa.edges:
        if edge.src == edge.dst or fspa.is_terminal(edge.src):
            continue
        cost = min(
            sum(1 for atom, positive in clause if positive and fspa.actionable[atom])
            for clause in edge.guard.clauses
        )
        into.setdefault(edge.dst, []).append((edge.src, cost))
    queue = [(0.0, q) for q in sorted(fspa.accepting)]
    for _, q in queue:
        hops[q] = 0.0
    heapq.heapify(queue)
    while queue:  # Dijkstra backwards from the accepting states
        dist, q = heapq.heappop(queue)
        if dist > hops[q]:
            continue
        for src, cost in into.get(q, ()):
            if dist + cost < hops[src]:
                hops[src] = dist + cost
                heapq.heappush(queue, (dist + cost, src))
    return hops


def _combine(node: Acceptance, values: list[float]) -> float:
    if node.op == "var":
        return float(values[node.index])
    parts = [_combine(child, values) for child in node.children]
    return float(sum(parts)) if node.op == "and" else float(min(parts))


class ShapingPotential:
    """``Phi(s, q)`` of one automaton, batched (see the module docstring)."""

    def __init__(self, automaton: Any, weights: Potential) -> None:
        self.automaton = automaton
        self.weights = weights
        self._hops = _HopMeasure(automaton)
        self._facts: dict[int, tuple[bool, float]] = {}

    def _fact(self, q: int) -> tuple[bool, float]:
        """(Phi is 0 here whatever the world state, the hop part of Phi)."""
        fact = self._facts.get(q)
        if fact is None:
            hops = self._hops(q)
            # terminal states carry no potential (the telescoping needs it), nor does a state
            # that cannot reach acceptance (a minimal FSPA folds those into the trap)
            zero = bool(self.automaton.is_terminal(q)) or not math.isfinite(hops)
            fact = (zero, 0.0 if zero else -self.weights.hop_weight * hops)
            self._facts[q] = fact
        return fact

    def tabulate(self) -> dict[str, Any]:
        """``Phi`` of an FSPA per state, as ``skillbank.runtime.shaping`` reads it."""
        fspa = self.automaton
        if not isinstance(fspa, FSPA):
            raise AutomatonError("only a skill's own FSPA tabulates its potential")
        offsets: list[float | None] = []
        for q in range(fspa.n_states):
            zero, offset = self._fact(q)
            offsets.append(None if zero else offset)
        return {
            "distance_weight": self.weights.distance_weight,
            "clip": self.weights.clip,
            "offsets": offsets,
            "clauses": [
                [[[fspa.atoms[a], bool(p)] for a, p in clause] for clause in fspa.D(q)]
                for q in range(fspa.n_states)
            ],
            "actionable": {a: bool(v) for a, v in zip(fspa.atoms, fspa.actionable, strict=True)},
        }

    def from_robustness(self, q: int, rho: float) -> float:
        """``Phi(s, q)`` given ``rho(s, D(q))`` (``-inf`` where ``D(q)`` has no clause)."""
        zero, offset = self._fact(q)
        if zero:
            return 0.0
        w = self.weights
        clipped = -w.clip if math.isnan(rho) else min(0.0, max(-w.clip, rho))
        return offset + w.distance_weight * clipped

    def __call__(self, qs: object, states: object) -> FloatArray:
        """``Phi(s, q)`` for rows of world states and automaton states."""
        q_arr = np.asarray(qs, dtype=np.int64)
        rho = np.asarray(self.automaton.d_robustness(q_arr, states), dtype=np.float64)
        w = self.weights
        clipped = np.clip(np.nan_to_num(rho, nan=-w.clip, neginf=-w.clip), -w.clip, 0.0)
        out = w.distance_weight * clipped
        for q in np.unique(q_arr).tolist():
            zero, offset = self._fact(int(q))
            mask = q_arr == q
            out[mask] = 0.0 if zero else out[mask] + offset
        return out
