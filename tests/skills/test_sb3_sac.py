"""The lean SAC update computes SB3's: bit for bit with SB3's Adam, to rounding with fused Adam."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC

from skillbank.errors import ConfigError
from skillbank.skills.config import PLATES_SAC, SACConfig
from skillbank.skills.sb3 import build_model, make_env
from skillbank.skills.sb3_sac import LeanSAC
from skillbank.skills.skill import build_fspa


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _trained(cls: type[SAC], steps: int, **kwargs: Any) -> SAC:
    """``cls`` on Pendulum, seeded and trained on its own (SB3 seeds the global generators)."""
    model = cls(
        "MlpPolicy",
        gym.make("Pendulum-v1"),
        policy_kwargs={"net_arch": [32, 32]},
        batch_size=32,
        learning_starts=50,
        seed=3,
        device="cpu",
        **kwargs,
    )
    model.learn(total_timesteps=steps)
    return model


def _weights(model: SAC) -> dict[str, torch.Tensor]:
    state = {f"policy.{k}": v for k, v in model.policy.state_dict().items()}
    state["log_ent_coef"] = model.log_ent_coef.detach().clone()
    return state


def test_lean_update_with_sb3_adam_is_sb3_bit_for_bit() -> None:
    sb3 = _trained(SAC, 250)
    lean = _trained(LeanSAC, 250, fused=False)
    assert sb3._n_updates == lean._n_updates == 200
    a, b = _weights(sb3), _weights(lean)
    assert a.keys() == b.keys()
    for name in a:
        assert torch.equal(a[name], b[name]), name
    # the optimisers' moments too, and the figures SB3 logs
    for opt_a, opt_b in (
        (sb3.actor.optimizer, lean.actor.optimizer),
        (sb3.critic.optimizer, lean.critic.optimizer),
    ):
        for sa, sb in zip(opt_a.state.values(), opt_b.state.values(), strict=True):
            for key in ("exp_avg", "exp_avg_sq"):
                assert torch.equal(sa[key], sb[key])
    for key in ("train/actor_loss", "train/critic_loss", "train/ent_coef", "train/ent_coef_loss"):
        assert sb3.logger.name_to_value[key] == lean.logger.name_to_value[key], key


def test_fused_adam_differs_from_sb3_by_rounding_only() -> None:
    start = _trained(SAC, 50)  # learning_starts: no update yet
    sb3 = _trained(SAC, 70)
    lean = _trained(LeanSAC, 70)
    a, b, s = _weights(sb3), _weights(lean), _weights(start)
    moved = max(float((a[k] - s[k]).abs().max()) for k in a)
    apart = max(float((a[k] - b[k]).abs().max()) for k in a)
    assert moved > 1e-3  # twenty updates moved the weights...
    assert apart < 1e-5  # ...and the fused arithmetic agrees with SB3's to rounding
    assert all(g["fused"] for g in lean.actor.optimizer.param_groups)
    assert all(g["fused"] for g in lean.critic.optimizer.param_groups)


def test_bfloat16_hidden_layers_stay_near_the_float32_update() -> None:
    start = _trained(SAC, 50)
    lean = _trained(LeanSAC, 70)
    half = _trained(LeanSAC, 70, bf16=True)
    a, b, s = _weights(lean), _weights(half), _weights(start)
    full = torch.cat([(a[k] - s[k]).flatten() for k in a])  # what twenty updates moved
    mixed = torch.cat([(b[k] - s[k]).flatten() for k in a])
    assert not torch.equal(full, mixed)  # bfloat16 products round differently...
    # ...and the twenty updates move the weights the same way (Adam turns tiny gradients of
    # either sign into whole steps, so single weights may differ by a few steps' worth)
    assert float((full - mixed).norm() / full.norm()) < 0.05
    assert float(full @ mixed / (full.norm() * mixed.norm())) > 0.99
    assert all(v.dtype == torch.float32 for v in half.policy.state_dict().values())
    # what SB3's own methods give after the update is what they gave before: float32 values
    obs = torch.zeros(4, 3)
    actions, _ = half.actor.action_log_prob(obs)
    assert actions.dtype == torch.float32
    assert all(q.dtype == torch.float32 for q in half.critic(obs, actions))


@pytest.mark.pybullet
def test_build_model_picks_the_update_and_the_lean_one_learns_on_the_plates() -> None:
    _, _, fspa = build_fspa("skillbank/PlatesEE-v0", "F psi_r")
    small = {**PLATES_SAC, "net_arch": (32, 32), "learning_starts": 40, "batch_size": 32}
    plain = build_model(
        cfg := SACConfig(budget=80, update="sb3", **small),
        make_env("skillbank/PlatesEE-v0", fspa, cfg),
    )
    assert type(plain) is SAC
    config = SACConfig(budget=80, **small)
    lean = build_model(config, make_env("skillbank/PlatesEE-v0", fspa, config))
    assert isinstance(lean, LeanSAC) and not lean.bf16
    half = SACConfig(budget=80, update="lean_bf16", **small)
    assert build_model(half, make_env("skillbank/PlatesEE-v0", fspa, half)).bf16
    before = {k: v.clone() for k, v in lean.policy.state_dict().items()}
    lean.learn(total_timesteps=config.budget)
    assert lean._n_updates == 40
    after = lean.policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)
    assert all(np.isfinite(v.numpy()).all() for v in after.values())


def test_the_update_is_a_checked_config_field() -> None:
    assert SACConfig().update == "lean"
    assert SACConfig(update="lean_bf16").update == "lean_bf16"
    assert SACConfig.from_dict(SACConfig(update="sb3").to_dict()).update == "sb3"
    with pytest.raises(ConfigError, match="update must be one of"):
        SACConfig(update="fast")
    with pytest.raises(ConfigError, match="update must be str"):
        SACConfig.from_dict({"algorithm": "sac", "update": 1})


def test_the_bfloat16_update_refuses_gsde() -> None:
    with pytest.raises(ConfigError, match="gSDE"):
        _trained(LeanSAC, 10, bf16=True, use_sde=True)
