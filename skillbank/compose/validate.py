"""Validation of a skill or composed policy in simulation: success rate with its uncertainty.

Episodes start from seeded resets (episode ``i`` resets its world with ``seed + i``, so a
validation is reproducible), run in waves of parallel environments with batched policy
inference, and end when the product automaton is final or trapped or the world's episode ends.
The report gives the success rate with a 95% interval, episode lengths, the robustness of every
trajectory against the composed TLTL formula, where failures ended (automaton states, traps),
a few kept trajectories, and, on a world with a known model, the exact success probability.
An optional sequential test (SPRT) stops as soon as the result against a threshold is decided.

This module holds the options, the run (sequential or fanned out) and the report; the rollouts
are :mod:`skillbank.compose.validate_rollouts`, the exact success probability
:mod:`skillbank.compose.validate_exact`, the worlds' models :mod:`skillbank.sim.models`.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from skillbank.compose.stats import SPRT, clopper_pearson_interval, wilson_interval
from skillbank.compose.validate_exact import exact_success, greedy_table, policy_product
from skillbank.compose.validate_rollouts import (
    EpisodeSummary,
    composed_formula,
    fan_out,
    rollout_chunk,
)
from skillbank.errors import ConfigError, WorldError
from skillbank.runtime import ComposedPolicy, load_policy
from skillbank.sim import resolve_world_id, world_signature
from skillbank.sim.models import world_model

logger = logging.getLogger(__name__)

#: Re-exported: the rollouts (validate_rollouts), the exact part (validate_exact) and the
#: world models (skillbank.sim.models) have modules of their own.
__all__ = [
    "INTERVALS",
    "EpisodeSummary",
    "ValidationOptions",
    "ValidationReport",
    "composed_formula",
    "exact_success",
    "greedy_table",
    "policy_product",
    "rollout_chunk",
    "validate_policy",
    "world_model",
]

ProgressFn = Callable[[float, str], None]
INTERVALS = ("wilson", "clopper-pearson")


@dataclass(frozen=True)
class ValidationOptions:
    """:param episodes: number of episodes (the most, with ``sprt``).
    :param seed: episode ``i`` resets with ``seed + i``.
    :param threshold: minimum success rate; ``passed`` compares the interval's lower bound.
    :param sprt: stop early once Wald's test decides against ``threshold``.
    :param n_envs: environments stepped together (one wave).
    """

    episodes: int = 200
    seed: int = 0
    threshold: float | None = None
    sprt: bool = False
    n_envs: int = 8
    keep_trajectories: int = 2
    interval: str = "wilson"
    exact: bool = True
    workers: int = 1
    executor: str = "local"

    def __post_init__(self) -> None:
        if not 1 <= self.episodes <= 1_000_000:
            raise ConfigError(f"episodes must lie in [1, 1000000], got {self.episodes}")
        if self.threshold is not None and not (
            math.isfinite(self.threshold) and 0.0 <= self.threshold <= 1.0
        ):
            raise ConfigError(f"threshold must lie in [0, 1], got {self.threshold}")
        if self.sprt and self.threshold is None:
            raise ConfigError("a sequential test needs a threshold")
        if not 1 <= self.n_envs <= 256:
            raise ConfigError(f"n_envs must lie in [1, 256], got {self.n_envs}")
        if not 1 <= self.workers <= 64 or self.executor not in ("local", "ray"):
            raise ConfigError("workers must lie in [1, 64] and executor be 'local' or 'ray'")
        if self.interval not in INTERVALS:
            raise ConfigError(f"unknown interval {self.interval!r} (use one of {INTERVALS})")

    @staticmethod
    def from_dict(data: dict[str, Any] | None) -> ValidationOptions:
        """Options from JSON; unknown names are refused with close matches."""
        data = dict(data or {})
        known = {f for f in ValidationOptions.__dataclass_fields__}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown validation option(s) {unknown}; known: {sorted(known)}")
        return ValidationOptions(**data)


@dataclass(frozen=True)
class ValidationReport:
    """What a validation found (see the module docstring); ``to_dict`` is its stored form."""

    world_id: str
    formula: str
    episodes: int
    successes: int
    success_rate: float
    ci_low: float
    ci_high: float
    interval: str
    threshold: float | None
    passed: bool | None
    sprt_decision: str | None
    mean_length: float
    max_length: int
    robustness_mean: float | None
    failures: dict[str, int]
    traps: int
    exact_success: float | None
    wall_time_s: float
    trajectories: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """As JSON."""
        return asdict(self)


def _check_world(manifest: dict[str, Any], world_id: str | None) -> str:
    wid = str(manifest["world_id"])
    if world_id is not None and resolve_world_id(world_id) != resolve_world_id(wid):
        raise WorldError(f"the policy is for {wid}, not for {world_id}")
    if world_signature(wid).to_dict() != manifest["signature"]:
        raise WorldError(f"the policy's state signature does not match the world {wid}")
    return wid


def validate_policy(
    policy: bytes | str | Path,
    options: ValidationOptions,
    world_id: str | None = None,
    progress: ProgressFn | None = None,
) -> ValidationReport:
    """Validate a policy bundle (bytes or path) in its world; see the module docstring."""
    start = time.perf_counter()
    policy_zip = policy if isinstance(policy, bytes) else Path(policy).read_bytes()
    loaded = load_policy(policy_zip)
    wid = _check_world(loaded.manifest, world_id)
    seeds = [options.seed + i for i in range(options.episodes)]
    episodes: list[EpisodeSummary] = []
    decision: str | None = None
    test = SPRT(options.threshold) if options.sprt and options.threshold is not None else None
    if test is None and (options.workers > 1 or options.executor == "ray"):
        episodes = fan_out(
            policy_zip,
            seeds,
            options.workers,
            options.executor,
            options.n_envs,
            options.keep_trajectories,
        )
    else:
        step = max(options.n_envs, 10)
        for begin in range(0, len(seeds), step):
            keep = max(0, options.keep_trajectories - len(episodes))
            episodes += rollout_chunk(policy_zip, seeds[begin : begin + step], options.n_envs, keep)
            if progress is not None:
                progress(len(episodes) / len(seeds), f"{len(episodes)}/{len(seeds)} episodes")
            if test is not None:
                decision = test.decide(sum(e.satisfied for e in episodes), len(episodes))
                if decision != "continue":
                    break
    return _report(loaded, wid, episodes, options, decision, time.perf_counter() - start)


def _report(
    policy: ComposedPolicy,
    world_id: str,
    episodes: list[EpisodeSummary],
    options: ValidationOptions,
    decision: str | None,
    wall: float,
) -> ValidationReport:
    n = len(episodes)
    k = sum(e.satisfied for e in episodes)
    ci = (wilson_interval if options.interval == "wilson" else clopper_pearson_interval)(k, n)
    passed: bool | None = None
    if options.threshold is not None:
        if decision in ("accept", "reject"):
            passed = decision == "accept"
        else:
            passed = ci.low >= options.threshold
    failed = [e for e in episodes if not e.satisfied]
    rhos = [e.robustness for e in episodes if math.isfinite(e.robustness)]
    kept = [
        {
            "seed": e.seed,
            "satisfied": e.satisfied,
            "automaton": list(e.automaton),
            "states": e.states,
        }
        for e in episodes
        if e.states is not None
    ]
    return ValidationReport(
        world_id=world_id,
        formula=composed_formula(policy.manifest),
        episodes=n,
        successes=k,
        success_rate=k / n,
        ci_low=ci.low,
        ci_high=ci.high,
        interval=options.interval,
        threshold=options.threshold,
        passed=passed,
        sprt_decision=decision,
        mean_length=float(np.mean([e.length for e in episodes])),
        max_length=max(e.length for e in episodes),
        robustness_mean=float(np.mean(rhos)) if rhos else None,
        failures=dict(Counter(str(list(e.automaton)) for e in failed)),
        traps=sum(e.terminal for e in failed),
        exact_success=exact_success(policy) if options.exact else None,
        wall_time_s=wall,
        trajectories=kept,
    )
