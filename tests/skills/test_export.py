"""``export_sb3``: a user's SB3 model plus its spec becomes a bundle with the same Q-values."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from skills_cases import PHI_2, grid_augmented, grid_fspa

from skillbank.errors import ArtifactError, ConfigError
from skillbank.skills.bundle import load_bundle
from skillbank.skills.config import DQNConfig
from skillbank.skills.export import export_sb3
from skillbank.skills.sb3 import build_model, make_env
from skillbank.skills.skill import skill_from_bundle

# the module trains its model once: its tests run in one xdist worker
pytestmark = pytest.mark.xdist_group("skills-export")

GRID = "skillbank/GridWorld-v0"


@pytest.fixture(scope="module")
def user_model() -> object:
    """A DQN trained briefly by "the user's own script" on FSPAEnv(grid, F b)."""
    torch.set_num_threads(1)
    config = DQNConfig(budget=600, learning_starts=200, net_arch=(16, 16))
    model = build_model(config, make_env(GRID, grid_fspa(PHI_2), config))
    model.learn(total_timesteps=600)
    return model


def _augmented_obs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    aug = grid_augmented(PHI_2)
    obs = np.repeat(aug.cell_obs, aug.n_q, axis=0)
    q = np.tile(np.arange(aug.n_q), aug.n_cells)
    return obs, q, np.concatenate([obs, np.eye(aug.n_q, dtype=np.float32)[q]], axis=1)


def test_export_of_a_model_object_keeps_q_values_and_replay(
    user_model: object, tmp_path: Path
) -> None:
    digest = export_sb3(user_model, PHI_2, GRID, "reach_b", tmp_path / "b.zip", "v1")
    bundle = load_bundle(tmp_path / "b.zip")
    skill = skill_from_bundle(bundle)
    obs, q, full = _augmented_obs()
    with torch.no_grad():
        expected = user_model.q_net(torch.from_numpy(full)).numpy()  # type: ignore[attr-defined]
    np.testing.assert_allclose(skill.critic.q_values(obs, q), expected, rtol=1e-6, atol=1e-6)
    assert len(digest) == 64
    assert bundle.manifest.algorithm == "dqn" and bundle.manifest.critic.kind == "mlp_q"
    assert len(skill.replay) == 600 and skill.config.net_arch == (16, 16)


def test_export_of_a_saved_zip_equals_export_of_the_object(
    user_model: object, tmp_path: Path
) -> None:
    user_model.save(tmp_path / "user_dqn.zip")  # type: ignore[attr-defined]
    export_sb3(tmp_path / "user_dqn.zip", PHI_2, GRID, "reach_b", tmp_path / "from_file")
    export_sb3(user_model, PHI_2, GRID, "reach_b", tmp_path / "from_object")
    a = skill_from_bundle(load_bundle(tmp_path / "from_file"))
    b = skill_from_bundle(load_bundle(tmp_path / "from_object"))
    obs, q, _ = _augmented_obs()
    np.testing.assert_array_equal(a.critic.q_values(obs, q), b.critic.q_values(obs, q))
    assert len(a.replay) == 0  # a saved SB3 zip holds no replay buffer


def test_a_model_for_another_spec_is_refused(user_model: object, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"shape \(4,\).*\(6,\)"):
        export_sb3(user_model, "F r & F g", GRID, "reach_rg", tmp_path / "x.zip")


def test_a_file_that_is_not_an_sb3_zip_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "model.zip"
    path.write_bytes(b"not a zip")
    with pytest.raises(ArtifactError, match="not a Stable-Baselines3 model zip"):
        export_sb3(path, PHI_2, GRID, "reach_b", tmp_path / "out.zip")
