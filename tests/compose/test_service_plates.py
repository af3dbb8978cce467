"""Composition of continuous skills on the plates world: actor extraction end to end.

The skills are the zoo's trained ``traverse`` and ``interrupt`` (training is checked in
tests/skills); this checks the pipeline (bundle, compose, distil, extract, package, run,
validate) with tiny extraction budgets, not success rates (bench/composition_vs_scratch.py
does).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.runtime import load_policy

pytestmark = pytest.mark.pybullet


@pytest.mark.parametrize("method", ["max", "average"])
def test_continuous_composition_gives_a_runnable_actor(
    zoo_plates_operands: list[Operand], method: str
) -> None:
    options = CompositionOptions(
        method=method,
        extraction="actor",
        extraction_updates=40,
        distill_updates=40,
        objective="ddpg",
        gpi_samples=4,  # the teacher: a small zero-shot search over the 8192 distilled pairs
        gpi_iterations=1,
    )
    outcome = compose(zoo_plates_operands, parse_query("traverse & interrupt"), options)
    assert outcome.record["extraction"]["kind"] == "actor"
    assert outcome.record["extraction"]["updates"] == 40
    assert outcome.record["extraction"]["distill_updates"] == 40  # it imitated the gpi policy
    assert outcome.product["n_states"] >= 4
    policy = load_policy(outcome.policy_zip)
    assert policy.policy_type == "actor"
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.3, 0.7, size=(16, 22))
    policy.reset(obs)
    actions = policy.act(obs)
    assert actions.shape == (16, 3)
    low = np.array(policy.manifest["action_space"]["low"])
    high = np.array(policy.manifest["action_space"]["high"])
    assert np.all(actions >= low - 1e-6) and np.all(actions <= high + 1e-6)
    # The runtime feeds the actor obs ++ the concatenated one-hots of the component states.
    x = np.concatenate([obs, policy.tracker.encode(policy.automaton_states)], axis=1)
    assert policy.actor is not None
    with torch.no_grad():
        direct = policy.actor.torch_act(torch.from_numpy(x.astype(np.float32))).numpy()
    np.testing.assert_allclose(actions, direct, rtol=1e-6)
    report = validate_policy(outcome.policy_zip, ValidationOptions(episodes=4, n_envs=2))
    assert report.episodes == 4 and report.exact_success is None
    assert 0 <= report.success_rate <= 1 and report.max_length <= 100
