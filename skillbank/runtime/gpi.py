"""Zero-shot action selection over stored skills (generalised policy improvement).

At ``(s, q)`` the composed policy acts with the candidate action of highest composed value
``Q(s, a, q)``. The candidates are each relevant component's own actor action at ``(s, q_i)``
(Barreto et al. 2017 take the max over several policies' values in the same way), each with
``samples`` Gaussian perturbations, then ``iterations - 1`` rounds of the cross-entropy method:
``samples`` draws from the Gaussian fitted to the ``elite`` best candidates so far. A state with
``k`` relevant components scores ``k (1 + samples) + (iterations - 1) samples`` actions. The
perturbations come from a fixed table of standard
normal draws (:func:`noise_table`, seeded), so the policy is a deterministic function of the
state: the library's policy and the downloaded runtime's choose the same actions.

This module needs numpy alone; scoring is a callable, so the library (``ComposedCritic``) and
the runtime (critics read from the policy bundle) share the search.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.arrays import Float64Array as FloatArray
from skillbank.errors import ConfigError

#: ``score(rows (N,), actions (N, A)) -> (N,)``: the composed value of each action at the state
#: of the row it belongs to (the search flattens its candidates into one batch).
ScoreFn = Callable[[NDArray[np.int64], FloatArray], FloatArray]
#: Work per state and relevant component is bounded: ``(1 + samples) * iterations`` at most this.
MAX_CANDIDATES = 4096


@dataclass(frozen=True)
class GPIConfig:
    """:param samples: Gaussian perturbations of each component's proposal (and CEM samples
        per component in later rounds).
    :param iterations: rounds of search; 1 is the proposals and their perturbations alone.
    :param elite: candidates kept to fit each CEM round's Gaussian.
    :param noise: the first round's standard deviation, as a fraction of half the action range.
    :param seed: seed of the fixed perturbation table.

    The defaults are measured (``bench/gpi_settings.py``): with end-effector control the
    actors' own proposals already do as well as any search; with joint control (7 dimensions)
    perturbations and a round of refinement raise success (0.66 with one perturbation and no
    refinement, 0.76 with these defaults, 0.77-0.78 with 2-4x more work), at 1.9x the time.
    """

    samples: int = 16
    iterations: int = 2
    elite: int = 4
    noise: float = 0.3
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("samples", "iterations", "elite"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"gpi {name} must be an integer >= 1, got {value!r}")
        if not (isinstance(self.noise, int | float) and math.isfinite(self.noise)):
            raise ConfigError(f"gpi noise must be a finite number, got {self.noise!r}")
        if not 0.0 <= float(self.noise) <= 2.0:
            raise ConfigError(f"gpi noise must lie in [0, 2], got {self.noise}")
        if (1 + self.samples) * self.iterations > MAX_CANDIDATES:
            raise ConfigError(
                f"gpi: (1 + samples) * iterations = {(1 + self.samples) * self.iterations} "
                f"candidates per component exceeds {MAX_CANDIDATES}"
            )

    def to_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (what :meth:`from_dict` reads)."""
        return asdict(self)

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> GPIConfig:
        """Settings from a dict; refuses unknown keys and invalid values (ConfigError)."""
        known = {f.name for f in fields(GPIConfig)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown gpi setting(s) {unknown}; known: {sorted(known)}")
        return GPIConfig(**dict(data))


def noise_table(config: GPIConfig, action_dim: int) -> FloatArray:
    """The fixed standard normal draws ``(iterations, samples, action_dim)`` of the search."""
    rng = np.random.default_rng(config.seed)
    return rng.standard_normal((config.iterations, config.samples, action_dim))


def gpi_actions(
    proposals: FloatArray,
    relevant: NDArray[np.bool_],
    score: ScoreFn,
    low: FloatArray,
    high: FloatArray,
    config: GPIConfig,
    table: FloatArray,
) -> FloatArray:
    """The best candidate action per row.

    :param proposals: ``(n, k, A)`` each component actor's action at the row's state.
    :param relevant: ``(n, k)`` components still relevant (only their proposals seed the
        search); a row with none (a terminal product state) takes component 0's proposal.
    """
    n, _, dim = proposals.shape

    def scored(candidates: FloatArray) -> FloatArray:
        m = candidates.shape[1]
        rows = np.repeat(np.arange(n), m)
        return score(rows, candidates.reshape(n * m, dim)).reshape(n, m)

    low = np.asarray(low, dtype=np.float64).reshape(1, 1, dim)
    high = np.asarray(high, dtype=np.float64).reshape(1, 1, dim)
    half = 0.5 * (high - low)
    seeds = np.asarray(proposals, dtype=np.float64)
    # round 0: every proposal and its perturbations; irrelevant components' ones are masked out
    noise = config.noise * half[:, :, None, :] * table[0][None, None, :, :]  # (1, 1, S, A)
    perturbed = seeds[:, :, None, :] + noise  # (n, k, S, A)
    cands = np.concatenate([seeds[:, :, None, :], perturbed], axis=2).reshape(n, -1, dim)
    cands = np.clip(cands, low, high)
    origin = np.repeat(np.asarray(relevant, dtype=bool), 1 + config.samples, axis=1)
    values = np.where(origin, scored(cands), -np.inf)
    for round_ in range(1, config.iterations):
        elite = min(config.elite, cands.shape[1])
        top = np.argsort(-values, axis=1)[:, :elite]
        chosen = np.take_along_axis(cands, top[:, :, None], axis=1)
        ok = np.isfinite(np.take_along_axis(values, top, axis=1))[:, :, None]
        weight = np.maximum(ok.sum(axis=1), 1)
        mean = np.where(ok, chosen, 0.0).sum(axis=1) / weight
        var = np.where(ok, (chosen - mean[:, None, :]) ** 2, 0.0).sum(axis=1) / weight
        std = np.maximum(np.sqrt(var), 0.05 * half[:, 0, :])
        fresh = np.clip(mean[:, None, :] + std[:, None, :] * table[round_][None], low, high)
        fresh_values = scored(fresh)
        any_ok = ok.any(axis=1)  # (n, 1): rows with no relevant component keep -inf
        fresh_values = np.where(any_ok, fresh_values, -np.inf)
        cands = np.concatenate([cands, fresh], axis=1)
        values = np.concatenate([values, fresh_values], axis=1)
    best = np.argmax(values, axis=1)
    out: FloatArray = cands[np.arange(n), best]
    none = ~np.asarray(relevant, dtype=bool).any(axis=1)
    out[none] = np.clip(seeds[none, 0], low[0], high[0])
    return out
