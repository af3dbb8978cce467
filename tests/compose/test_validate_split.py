"""Validation gives the reports it gave before its rollouts, its exact evaluation and the
worlds' models moved into modules of their own (recorded then; wall time left out, the kept
trajectories by digest)."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from typing import Any

import pytest

from skillbank.compose import validate, validate_exact, validate_rollouts
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.sim import models

Stay = Callable[[str], bytes]

OPTIONS: dict[str, dict[str, Any]] = {
    "plain": {"episodes": 60, "seed": 11, "keep_trajectories": 3},
    "sprt": {"episodes": 200, "seed": 4, "threshold": 0.5, "sprt": True},
}

EXPECTED: dict[str, dict[str, Any]] = {
    "plain": {
        "world_id": "skillbank/GridWorld-v0",
        "formula": "(F b)",
        "episodes": 60,
        "successes": 14,
        "success_rate": 0.23333333333333334,
        "ci_low": 0.1443956173664283,
        "ci_high": 0.35436270377601964,
        "interval": "wilson",
        "threshold": None,
        "passed": None,
        "sprt_decision": None,
        "mean_length": 179.51666666666668,
        "max_length": 200,
        "robustness_mean": -0.8166666666666667,
        "failures": {"[0]": 46},
        "traps": 0,
        "exact_success": 0.2244538792170152,
        "trajectories_sha256": "c639df8796a006d3de56331c8f6889d78ec72c2932c0b2d8ceedda90f00e25bc",
    },
    "sprt": {
        "world_id": "skillbank/GridWorld-v0",
        "formula": "(F b)",
        "episodes": 30,
        "successes": 7,
        "success_rate": 0.23333333333333334,
        "ci_low": 0.11792388144489496,
        "ci_high": 0.40928326158122164,
        "interval": "wilson",
        "threshold": 0.5,
        "passed": False,
        "sprt_decision": "reject",
        "mean_length": 171.73333333333332,
        "max_length": 200,
        "robustness_mean": -0.5666666666666667,
        "failures": {"[0]": 23},
        "traps": 0,
        "exact_success": 0.2244538792170152,
        "trajectories_sha256": "2196a869f05645a9feb10e3938dbf63c02120f11e32d65995f74e5ae50f3333c",
    },
}


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_reports_are_the_recorded_ones(name: str, stay_policy: Stay) -> None:
    report = validate_policy(stay_policy("F b"), ValidationOptions(**OPTIONS[name])).to_dict()
    report.pop("wall_time_s")
    trajectories = report.pop("trajectories")
    digest = hashlib.sha256(json.dumps(trajectories).encode()).hexdigest()
    report["trajectories_sha256"] = digest
    want = EXPECTED[name]
    assert set(report) == set(want)
    for key, value in want.items():
        if isinstance(value, float):
            assert report[key] == pytest.approx(value, rel=1e-12), key
        else:
            assert report[key] == value, key


def test_the_old_names_stay_importable_from_validate() -> None:
    assert validate.world_model is models.world_model
    assert validate.exact_success is validate_exact.exact_success
    assert validate.greedy_table is validate_exact.greedy_table
    assert validate.policy_product is validate_exact.policy_product
    assert validate.rollout_chunk is validate_rollouts.rollout_chunk
    assert validate.composed_formula is validate_rollouts.composed_formula


def test_world_models() -> None:
    model, horizon = models.world_model("skillbank/GridWorld-v0")
    assert model is not None and horizon == 200
