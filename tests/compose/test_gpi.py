"""The zero-shot (gpi) composed policy: library and runtime agree, the search is sound, bad
settings are refused. The skills are the zoo's trained traverse and interrupt (trained with
shaping, so that the runtime's tabulated potential is exercised); success rates come from the
benchmarks."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from skillbank.acceptance import Acceptance
from skillbank.automata import product
from skillbank.compose.critic import ComposedCritic
from skillbank.compose.gpi import GPIPolicy
from skillbank.compose.package import formula_tree
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand, compose
from skillbank.errors import ConfigError
from skillbank.runtime import load_policy
from skillbank.runtime.gpi import GPIConfig
from skillbank.runtime.predicates import evaluate_robustness
from skillbank.runtime.shaping import TabulatedPotential
from skillbank.skills.skill import TrainedSkill, skill_from_bundle

pytestmark = pytest.mark.pybullet


@pytest.fixture(scope="module")
def shaped_operands(zoo_plates_operands: list[Operand]) -> list[Operand]:
    """The zoo's skills, whose critics carry the shaping potential."""
    for op in zoo_plates_operands:
        assert op.bundle.manifest.config["shaping"] is True
    return zoo_plates_operands


def _states(n: int, seed: int = 0) -> np.ndarray[Any, Any]:
    """Plates observations near the workspace: plates, hand and end effector close together
    often enough that progress guards and robustness clauses vary."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.3, 0.7, size=(n, 22))


def test_runtime_robustness_and_potential_match_the_library(
    shaped_operands: list[Operand],
) -> None:
    skill = skill_from_bundle(shaped_operands[1].bundle)
    states = _states(256)
    trees = {
        text: formula_tree(atom, skill.fspa.signature)
        for text, atom in zip(skill.fspa.atoms, skill.fspa.atom_formulas, strict=True)
    }
    library = skill.fspa.atom_robustness(states)
    for k, text in enumerate(skill.fspa.atoms):
        np.testing.assert_allclose(evaluate_robustness(trees[text], states), library[:, k])
    potential = skill.critic.potential  # type: ignore[attr-defined]
    runtime = TabulatedPotential(potential.tabulate(), trees)
    qs = np.random.default_rng(1).integers(0, skill.fspa.n_states, len(states))
    np.testing.assert_allclose(runtime(qs, states), potential(qs, states), atol=1e-12)


@pytest.mark.parametrize(
    ("formula", "method"), [("traverse & interrupt", "max"), ("traverse | interrupt", "average")]
)
def test_library_and_runtime_choose_the_same_actions(
    shaped_operands: list[Operand], formula: str, method: str
) -> None:
    options = CompositionOptions(method=method, gpi_samples=8, gpi_iterations=3)
    outcome = compose(shaped_operands, parse_query(formula), options)
    assert outcome.record["extraction"]["kind"] == "gpi"
    policy = load_policy(outcome.policy_zip)
    assert policy.policy_type == "gpi"
    skills = [skill_from_bundle(op.bundle) for op in shaped_operands]
    prod = product([s.fspa for s in skills], parse_query(formula).acceptance())
    critic = ComposedCritic([s.critic for s in skills], prod, method)
    space = skills[0].action_space
    library = GPIPolicy(
        critic, [s.actor for s in skills], space["low"], space["high"], options.gpi_config()
    )
    states = _states(64, seed=2)
    rng = np.random.default_rng(3)
    qs = np.array(prod.non_terminal_states())[
        rng.integers(0, 10**6, len(states)) % len(prod.non_terminal_states())
    ]
    tuples = np.array([prod.component_states(int(q)) for q in qs], dtype=np.int64)
    expected = library.act(states, qs)
    np.testing.assert_allclose(policy.gpi_act(states, tuples), expected, rtol=1e-5, atol=1e-6)
    # the runtime's composed values agree with the library's on the chosen actions
    np.testing.assert_allclose(
        policy.q_values(states, tuples, expected.astype(np.float32)),
        critic.q_values(states, qs, expected.astype(np.float32)),
        rtol=1e-5,
        atol=1e-5,
    )


class _PeakCritic:
    """A continuous critic whose best action is exactly a given actor's: ``-|a - pi(s, q)|^2``."""

    kind, discrete = "twin_q", False

    def __init__(self, actor: Any, n_fspa_states: int) -> None:
        self.actor, self.n_fspa_states = actor, n_fspa_states

    def q_values(self, obs: Any, q: Any, actions: Any = None) -> np.ndarray[Any, Any]:
        best = self.actor.act(np.asarray(obs, dtype=np.float32), np.asarray(q))
        return -np.sum((np.asarray(actions) - best) ** 2, axis=1).astype(np.float64)

    def arch(self) -> dict[str, Any]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}


def test_one_component_acts_like_its_actor_where_the_actor_is_best(
    shaped_operands: list[Operand],
) -> None:
    skill: TrainedSkill = skill_from_bundle(shaped_operands[0].bundle)
    prod = product([skill.fspa], Acceptance.var(0))
    critic = ComposedCritic([_PeakCritic(skill.actor, skill.fspa.n_states)], prod)  # type: ignore[list-item]
    space = skill.action_space
    policy = GPIPolicy(critic, [skill.actor], space["low"], space["high"], GPIConfig(iterations=3))
    states = _states(128, seed=4)
    qs = np.array(prod.non_terminal_states())[
        np.arange(len(states)) % len(prod.non_terminal_states())
    ]
    tuples = np.array([prod.component_states(int(q)) for q in qs], dtype=np.int64)
    assert skill.actor is not None
    own = skill.actor.act(states.astype(np.float32), tuples[:, 0])
    np.testing.assert_allclose(policy.act(states, qs), own, rtol=1e-6, atol=1e-6)


def test_a_gpi_policy_runs_without_the_rest_of_the_stack(
    shaped_operands: list[Operand], tmp_path: Path, without_heavy_imports: Callable[[str, str], str]
) -> None:
    outcome = compose(shaped_operands, parse_query("traverse & interrupt"), CompositionOptions())
    path = tmp_path / "policy.zip"
    path.write_bytes(outcome.policy_zip)
    states = _states(8, seed=5)
    policy = load_policy(path)
    policy.reset(states)
    expected = policy.act(states)
    out = without_heavy_imports(
        f"""
        import json, sys
        import numpy as np
        from skillbank.runtime import load_policy
        policy = load_policy({str(path)!r})
        states = np.array(json.loads(sys.stdin.read()))
        policy.reset(states)
        print(json.dumps(policy.act(states).tolist()))
        """,
        json.dumps(states.tolist()),
    )
    np.testing.assert_allclose(np.array(json.loads(out)), expected, rtol=1e-6)


@pytest.mark.parametrize(
    "bad",
    [
        {"extraction": "telepathy"},
        {"gpi_samples": 0},
        {"gpi_samples": -3},
        {"gpi_iterations": 0},
        {"gpi_elite": 0},
        {"gpi_noise": -0.1},
        {"gpi_noise": float("nan")},
        {"distill_updates": -1},
        {"gpi_samples": 5000},
    ],
)
def test_bad_extraction_settings_are_refused(bad: dict[str, Any]) -> None:
    with pytest.raises(ConfigError) as info:
        CompositionOptions.from_dict(bad)
    if "extraction" in bad:
        assert "gpi" in str(info.value) and "actor" in str(info.value)
