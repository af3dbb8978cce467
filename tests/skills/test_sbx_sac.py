"""The benchmarks' SBX trainer (bench/sbx_sac.py): its skill is skillbank's plain-torch critic
and actor, with SBX's values and actions."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("sbx")
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from sbx_sac import build_sbx_model, critic_from_sbx, sbx_parts

from skillbank.skills.actors import GaussianActor
from skillbank.skills.config import SACConfig
from skillbank.skills.critics import TwinQCritic
from skillbank.skills.sb3 import make_env
from skillbank.skills.skill import build_fspa

_WORLD = "skillbank/PlatesEE-v0"


@pytest.mark.pybullet
def test_sbx_weights_copied_into_torch_give_sbx_values_and_actions() -> None:
    _, _, fspa = build_fspa(_WORLD, "F(psi_r & F psi_g)")
    config = SACConfig(
        budget=300, learning_starts=100, net_arch=(32, 16), horizon=30, counterfactual=True
    )
    model = build_sbx_model(config, make_env(_WORLD, fspa, config))
    model.learn(total_timesteps=config.budget)
    critic, actor, replay = sbx_parts(model, fspa, config)
    assert isinstance(critic, TwinQCritic) and isinstance(actor, GaussianActor)
    assert len(replay) == 300  # the observed steps only, as with SB3
    n_q = int(fspa.encoding_dim)
    obs = np.concatenate([replay.obs[:20], np.eye(n_q, dtype=np.float32)[replay.fspa_q[:20]]], 1)
    sbx_actions, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(
        actor.act(replay.obs[:20], replay.fspa_q[:20]), sbx_actions, atol=1e-5
    )
    policy = model.policy
    scaled = policy.scale_action(sbx_actions)
    want = np.asarray(policy.qf.apply(policy.qf_state.params, obs, scaled)).min(axis=0)[:, 0]
    raw = critic_from_sbx(model, n_q, list(config.net_arch))
    got = raw.q_values(replay.obs[:20], replay.fspa_q[:20], sbx_actions)
    np.testing.assert_allclose(got, want, atol=1e-4)
