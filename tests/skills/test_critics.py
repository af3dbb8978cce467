"""Critics and actors rebuilt from arrays agree with the SB3 networks they came from."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from skillbank.errors import ArtifactError, ShapeError
from skillbank.skills.actors import actor_from_arrays
from skillbank.skills.critics import MLPQCritic, TabularCritic, TwinQCritic, critic_from_arrays
from skillbank.skills.sb3_weights import actor_from_sb3, critic_from_sb3

OBS_DIM = 4
N_Q = 3
LOW = np.array([-1.0, 0.0, -2.0], dtype=np.float32)
HIGH = np.array([1.0, 2.0, 0.5], dtype=np.float32)


class _AugmentedStub(gym.Env[np.ndarray, Any]):
    """A flat observation ``obs ++ one_hot(q)`` of the size FSPAEnv would give."""

    def __init__(self, discrete: bool) -> None:
        self.observation_space = gym.spaces.Box(-10, 10, (OBS_DIM + N_Q,), np.float32)
        self.action_space = (
            gym.spaces.Discrete(5) if discrete else gym.spaces.Box(LOW, HIGH, dtype=np.float32)
        )

    def reset(self, *, seed: int | None = None, options: Any = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(OBS_DIM + N_Q, np.float32), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(OBS_DIM + N_Q, np.float32), 0.0, True, False, {}


def _batch(n: int = 32, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    q = rng.integers(0, N_Q, n)
    full = np.concatenate([obs, np.eye(N_Q, dtype=np.float32)[q]], axis=1)
    return obs, q, full


def _perturb(model: Any) -> None:
    """Random weights (SB3 initialises the output layers small; make the test discriminating)."""
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(torch.randn_like(p) * 0.3)


def test_dqn_critic_equals_sb3_q_net() -> None:
    from stable_baselines3 import DQN

    model = DQN("MlpPolicy", _AugmentedStub(True), policy_kwargs={"net_arch": [16, 8]}, seed=1)
    _perturb(model)
    critic = critic_from_sb3(model, N_Q)
    rebuilt = critic_from_arrays(critic.kind, critic.arch(), critic.state_dict())
    obs, q, full = _batch()
    with torch.no_grad():
        expected = model.q_net(torch.from_numpy(full)).numpy()
    assert isinstance(rebuilt, MLPQCritic)
    np.testing.assert_allclose(rebuilt.q_values(obs, q), expected, rtol=1e-6, atol=1e-6)
    actions = np.arange(32) % 5
    np.testing.assert_allclose(
        rebuilt.q_values(obs, q, actions), expected[np.arange(32), actions], atol=1e-6
    )


@pytest.mark.parametrize("algo", ["SAC", "TD3", "DDPG"])
def test_continuous_critic_and_actor_equal_sb3(algo: str) -> None:
    import stable_baselines3 as sb3

    cls = getattr(sb3, algo)
    model = cls("MlpPolicy", _AugmentedStub(False), policy_kwargs={"net_arch": [16, 8]}, seed=2)
    _perturb(model)
    critic = critic_from_sb3(model, N_Q)
    actor = actor_from_sb3(model, N_Q)
    assert actor is not None
    rebuilt = critic_from_arrays(critic.kind, critic.arch(), critic.state_dict())
    rebuilt_actor = actor_from_arrays(actor.kind, actor.arch(), actor.state_dict())
    assert isinstance(rebuilt, TwinQCritic)
    assert rebuilt.n_critics == (1 if algo == "DDPG" else 2)
    obs, q, full = _batch(seed=3)
    actions = np.random.default_rng(4).uniform(LOW, HIGH, size=(32, 3)).astype(np.float32)
    with torch.no_grad():
        scaled = torch.from_numpy(model.policy.scale_action(actions))
        twins = model.critic(torch.from_numpy(full), scaled)
        expected = torch.cat(twins, dim=1).min(dim=1).values.numpy()
    np.testing.assert_allclose(rebuilt.q_values(obs, q, actions), expected, rtol=1e-5, atol=1e-5)
    sb3_actions, _ = model.predict(full, deterministic=True)
    np.testing.assert_allclose(rebuilt_actor.act(obs, q), sb3_actions, rtol=1e-5, atol=1e-5)
    # The automaton state matters: the same obs with another q gives other values.
    other = rebuilt.q_values(obs, (q + 1) % N_Q, actions)
    assert not np.allclose(other, expected)


def test_twin_critic_is_the_min_of_its_networks() -> None:
    critic = TwinQCritic(OBS_DIM, N_Q, 3, [8], LOW, HIGH, n_critics=2)
    obs, q, full = _batch(seed=5)
    actions = np.zeros((32, 3), dtype=np.float32) + LOW
    x = torch.from_numpy(full)
    unit = torch.full((32, 3), -1.0)
    with torch.no_grad():
        each = [net(torch.cat([x, unit], 1)).squeeze(-1).numpy() for net in critic.nets]
    np.testing.assert_allclose(critic.q_values(obs, q, actions), np.minimum(*each), atol=1e-6)


def test_tabular_critic_indexes_cells_row_by_row() -> None:
    table = np.arange(80 * 2 * 5, dtype=np.float32).reshape(80, 2, 5)
    critic = TabularCritic(table, 8, 10, "y_major")
    obs = np.array([[3.0, 7.0], [0.0, 0.0], [7.0, 9.0]], dtype=np.float32)
    q = np.array([1, 0, 1])
    cells = [7 * 8 + 3, 0, 9 * 8 + 7]
    np.testing.assert_array_equal(critic.q_values(obs, q), table[cells, q])
    rebuilt = critic_from_arrays("tabular", critic.arch(), critic.state_dict())
    np.testing.assert_array_equal(rebuilt.q_values(obs, q), critic.q_values(obs, q))
    with pytest.raises(ShapeError, match="not cells"):
        critic.q_values(np.array([[8.0, 0.0]]), np.array([0]))
    with pytest.raises(ShapeError, match="outside"):
        critic.q_values(obs, np.array([1, 2, 0]))


def _dqn_arrays() -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    critic = MLPQCritic(OBS_DIM, N_Q, 5, [8])
    return critic.arch(), critic.state_dict()


def test_missing_and_extra_tensors_are_refused() -> None:
    arch, tensors = _dqn_arrays()
    del tensors["q.l1.bias"]
    tensors["surprise"] = np.zeros(3, np.float32)
    with pytest.raises(ArtifactError, match=r"missing: q\.l1\.bias; unexpected: surprise"):
        critic_from_arrays("mlp_q", arch, tensors)


@pytest.mark.parametrize(
    ("name", "bad", "message"),
    [
        ("q.l0.weight", np.zeros((8, 99), np.float32), "shape"),
        ("q.l0.weight", np.zeros((8, OBS_DIM + N_Q), np.float64), "dtype"),
        ("q.l0.bias", np.full(8, np.nan, np.float32), "non-finite"),
    ],
)
def test_bad_tensors_are_refused(name: str, bad: np.ndarray, message: str) -> None:
    arch, tensors = _dqn_arrays()
    tensors[name] = bad
    with pytest.raises(ArtifactError, match=message):
        critic_from_arrays("mlp_q", arch, tensors)


def test_bad_arch_and_kind_are_refused() -> None:
    arch, tensors = _dqn_arrays()
    with pytest.raises(ArtifactError, match="unknown critic kind"):
        critic_from_arrays("lookup", arch, tensors)
    with pytest.raises(ArtifactError, match="hidden"):
        critic_from_arrays("mlp_q", {**arch, "hidden": "8"}, tensors)
    with pytest.raises(ArtifactError, match="n_actions"):
        critic_from_arrays("mlp_q", {**arch, "n_actions": True}, tensors)
    twin = TwinQCritic(OBS_DIM, N_Q, 3, [8], LOW, HIGH)
    bad_bounds = {**twin.arch(), "action_low": [1.0, 2.0, 3.0]}
    with pytest.raises(ArtifactError, match="low < high"):
        critic_from_arrays("twin_q", bad_bounds, twin.state_dict())
    with pytest.raises(ArtifactError, match="unknown actor kind"):
        actor_from_arrays("stochastic", arch, tensors)


def test_wrong_input_shapes_are_refused() -> None:
    critic = MLPQCritic(OBS_DIM, N_Q, 5, [8])
    with pytest.raises(ShapeError, match="obs must have shape"):
        critic.q_values(np.zeros((3, OBS_DIM + 1)), np.zeros(3, int))
    with pytest.raises(ShapeError, match="integer"):
        critic.q_values(np.zeros((3, OBS_DIM)), np.zeros(3))
    twin = TwinQCritic(OBS_DIM, N_Q, 3, [8], LOW, HIGH)
    with pytest.raises(ShapeError, match="needs the actions"):
        twin.q_values(np.zeros((3, OBS_DIM)), np.zeros(3, int))
