"""Validation in simulation against exact answers and known probabilities."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.compose.validate import ValidationOptions, exact_success, validate_policy
from skillbank.errors import ConfigError, WorldError
from skillbank.runtime import load_policy

Stay = Callable[[str], bytes]


@pytest.mark.parametrize("seed", [0, 5000])
def test_sampled_success_brackets_the_exact_probability(seed: int, stay_policy: Stay) -> None:
    policy = stay_policy("F b")
    p = exact_success(load_policy(policy))
    assert p is not None and 0.1 < p < 0.4  # the "stay" policy succeeds only by slipping
    report = validate_policy(
        policy, ValidationOptions(episodes=300, seed=seed, interval="clopper-pearson")
    )
    assert report.episodes == 300
    assert report.ci_low <= p <= report.ci_high
    assert report.exact_success == pytest.approx(p)
    assert report.failures  # failures are reported with the automaton state they ended in
    assert sum(report.failures.values()) == 300 - report.successes


def test_composed_policy_passes_and_sprt_stops_early(grid_operands: dict[str, Operand]) -> None:
    outcome = compose(
        [grid_operands["phi1"], grid_operands["phi2"]],
        parse_query("phi1 & phi2"),
        CompositionOptions(),
    )
    report = validate_policy(outcome.policy_zip, ValidationOptions(episodes=100, threshold=0.9))
    assert report.passed is True and report.success_rate >= 0.95
    assert report.robustness_mean is not None and report.robustness_mean > 0
    assert report.formula == "((F r & F g) & (F b))"
    assert len(report.trajectories) == 2
    sequential = validate_policy(
        outcome.policy_zip, ValidationOptions(episodes=500, threshold=0.9, sprt=True)
    )
    assert sequential.sprt_decision == "accept" and sequential.episodes < 500


def test_sprt_rejects_a_poor_policy(stay_policy: Stay) -> None:
    report = validate_policy(
        stay_policy("F b"), ValidationOptions(episodes=400, threshold=0.9, sprt=True)
    )
    assert report.sprt_decision == "reject" and report.passed is False
    assert report.episodes < 400


def test_same_seed_same_report(stay_policy: Stay) -> None:
    policy = stay_policy("F b & F r")
    a = validate_policy(policy, ValidationOptions(episodes=40, seed=7, exact=False))
    b = validate_policy(policy, ValidationOptions(episodes=40, seed=7, exact=False))
    assert (a.successes, a.mean_length, a.failures) == (b.successes, b.mean_length, b.failures)


def test_process_fan_out_gives_the_same_counts(stay_policy: Stay) -> None:
    policy = stay_policy("F b")
    single = validate_policy(policy, ValidationOptions(episodes=40, seed=3, exact=False))
    fanned = validate_policy(policy, ValidationOptions(episodes=40, seed=3, exact=False, workers=2))
    assert single.successes == fanned.successes
    assert single.mean_length == fanned.mean_length


@pytest.mark.parametrize(
    "options",
    [
        {"episodes": 0},
        {"threshold": 1.5},
        {"threshold": -0.1},
        {"sprt": True},
        {"interval": "bayes"},
        {"colour": "red"},
    ],
)
def test_bad_options_are_refused(options: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        ValidationOptions.from_dict(options)


def test_a_policy_for_another_world_is_refused(stay_policy: Stay) -> None:
    with pytest.raises(WorldError, match="GridWorld"):
        validate_policy(stay_policy("F b"), ValidationOptions(episodes=5), world_id="plates")


@pytest.mark.ray
def test_ray_fan_out_gives_the_same_counts(stay_policy: Stay) -> None:
    policy = stay_policy("F b")
    options = {"episodes": 30, "seed": 11, "exact": False}
    single = validate_policy(policy, ValidationOptions(**options))
    import ray

    started_here = not ray.is_initialized()
    try:
        fanned = validate_policy(policy, ValidationOptions(**options, workers=2, executor="ray"))
    finally:
        if started_here:
            ray.shutdown()
    assert (single.successes, single.mean_length) == (fanned.successes, fanned.mean_length)
