"""Trained skills: dispatch on the config, and the round trip through a bundle on disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from skills_cases import PHI_1, PHI_2

from skillbank.errors import ArtifactError, UnknownPredicateError, WorldError
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import SACConfig, TabularQConfig, ValueIterationConfig
from skillbank.skills.critics import TabularCritic
from skillbank.skills.skill import skill_from_bundle, to_bundle, train_skill

GRID = "skillbank/GridWorld-v0"


def test_value_iteration_skill_round_trips_through_a_zip(tmp_path: Path) -> None:
    skill = train_skill("grid", PHI_1, ValueIterationConfig())
    assert skill.world_id == GRID and skill.algorithm == "value_iteration"
    assert skill.record.metrics["exact_success_probability"] > 0.99
    digest = save_bundle(to_bundle(skill, "visit_r_and_g", "v1"), tmp_path / "skill.zip")
    loaded = load_bundle(tmp_path / "skill.zip")
    back = skill_from_bundle(loaded)
    assert len(digest) == 64
    assert back.config == skill.config and back.record == skill.record
    assert back.fspa.to_json() == skill.fspa.to_json()
    obs, q = skill.replay.obs, skill.replay.fspa_q
    np.testing.assert_array_equal(back.critic.q_values(obs, q), skill.critic.q_values(obs, q))
    np.testing.assert_array_equal(back.replay.actions, skill.replay.actions)
    assert loaded.manifest.critic.kind == "tabular" and loaded.manifest.discount == 0.95


def test_tabular_skill_in_a_directory_bundle(tmp_path: Path) -> None:
    skill = train_skill(GRID, PHI_2, TabularQConfig(n_updates=300_000, n_envs=256))
    assert isinstance(skill.critic, TabularCritic)
    save_bundle(to_bundle(skill, "reach_b"), tmp_path / "reach_b")
    back = skill_from_bundle(load_bundle(tmp_path / "reach_b"))
    assert back.record.eval_success_rate == skill.record.eval_success_rate
    np.testing.assert_array_equal(back.critic.state_dict()["table"], skill.critic.table)


def test_a_bundle_whose_critic_does_not_fit_its_fspa_is_refused() -> None:
    skill = train_skill(GRID, PHI_2, ValueIterationConfig())
    bundle = to_bundle(skill, "reach_b")
    other = to_bundle(train_skill(GRID, PHI_1, ValueIterationConfig()), "reach_rg")
    wrong_tensors = type(bundle)(other.manifest, bundle.critic, None, bundle.replay, None)
    with pytest.raises(ArtifactError, match=r"shape \(80, 2, 5\), expected \(80, 4, 5\)"):
        skill_from_bundle(wrong_tensors)
    manifest = bundle.manifest.model_copy(update={"fspa": other.manifest.fspa})
    wrong_fspa = type(bundle)(manifest, bundle.critic, None, bundle.replay, None)
    with pytest.raises(ArtifactError, match="reads 2 automaton states, the FSPA has 4"):
        skill_from_bundle(wrong_fspa)


def test_specs_and_worlds_are_checked_before_training() -> None:
    with pytest.raises(UnknownPredicateError, match="did you mean 'b'"):
        train_skill(GRID, "F bb", ValueIterationConfig())
    with pytest.raises(WorldError, match="did you mean"):
        train_skill("skillbank/GridWorld-v9", PHI_2, ValueIterationConfig())


def test_an_exact_model_trainer_refuses_a_world_without_a_model() -> None:
    pytest.importorskip("pybullet")
    with pytest.raises(WorldError, match="exact model"):
        train_skill("skillbank/PlatesEE-v0", "F psi_b", TabularQConfig())


def test_continuous_config_on_the_grid_is_refused() -> None:
    from skillbank.errors import ConfigError

    with pytest.raises(ConfigError, match="continuous"):
        train_skill(GRID, PHI_2, SACConfig(budget=10))
