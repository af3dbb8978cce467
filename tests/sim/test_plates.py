"""The plates worlds: conformance, determinism, randomisation, reachability, the hand."""

from __future__ import annotations

from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest
from gymnasium.utils.env_checker import check_env

import skillbank.sim  # registers the worlds
from skillbank.errors import WorldError
from skillbank.sim.plates import PlatesBaseEnv, PlatesEEEnv, PlatesEnv
from skillbank.sim.signatures import SIGHT_HIGH, SIGHT_LOW
from skillbank.spec import Atom, compile_atoms

pytestmark = pytest.mark.pybullet
WORLDS = ["skillbank/Plates-v0", "skillbank/PlatesEE-v0"]


@pytest.fixture(scope="module")
def ee_env() -> Iterator[PlatesEEEnv]:
    env = PlatesEEEnv()
    yield env
    env.close()


def truth(env: PlatesBaseEnv, obs: np.ndarray) -> dict[str, bool]:
    names = env.signature.predicate_names
    values = compile_atoms([Atom(n) for n in names], env.signature).truth(obs.astype(np.float64))
    return dict(zip(names, (bool(v) for v in values), strict=True))


@pytest.mark.parametrize("world_id", WORLDS)
def test_check_env_passes(world_id: str) -> None:
    env = gym.make(world_id, render_mode="rgb_array").unwrapped
    try:
        check_env(env, skip_render_check=False)
    finally:
        env.close()


@pytest.mark.parametrize("world_id", WORLDS)
def test_same_seed_same_trajectory(world_id: str) -> None:
    def run(seed: int) -> np.ndarray:
        env = gym.make(world_id).unwrapped
        try:
            env.action_space.seed(99)
            obs, _ = env.reset(seed=seed)
            rows = [obs]
            for _ in range(40):
                obs, *_ = env.step(env.action_space.sample())
                rows.append(obs)
            obs, _ = env.reset()  # the next episode is fixed by the seed too
            rows.append(obs)
            return np.stack(rows)
        finally:
            env.close()

    first, again, other = run(3), run(3), run(4)
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)


def test_every_reset_redraws_joints_plates_and_hand(ee_env: PlatesEEEnv) -> None:
    obs_a, _ = ee_env.reset(seed=10)
    hand_a = ee_env.hand
    obs_b, _ = ee_env.reset()
    assert not np.allclose(obs_a[0:7], obs_b[0:7])
    assert not np.allclose(obs_a[7:16], obs_b[7:16])
    assert hand_a != ee_env.hand


def test_observation_layout_is_the_seeds(ee_env: PlatesEEEnv) -> None:
    obs, _ = ee_env.reset(seed=2, options={"hand_enter_step": 0})
    assert obs.shape == (22,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[0:7], ee_env.scene.q, atol=1e-6)
    for i, k in enumerate("rgb"):
        np.testing.assert_allclose(obs[7 + 3 * i : 10 + 3 * i], ee_env.plates[k], atol=1e-6)
    np.testing.assert_allclose(obs[16:19], ee_env.hand.position(0), atol=1e-6)
    np.testing.assert_allclose(obs[19:22], ee_env.scene.ee_position(), atol=1e-6)


def test_signature_marks_the_hand_in_sight_non_actionable() -> None:
    sig = skillbank.sim.world_signature("skillbank/Plates-v0")
    assert sig.dim == 22
    assert set(sig.predicate_names) == {"psi_r", "psi_g", "psi_b", "psi_h", "hand_in_sight"}
    assert not sig.is_actionable(Atom("hand_in_sight"))
    assert all(sig.is_actionable(Atom(f"psi_{k}")) for k in "rgbh")


def test_every_plate_is_reachable(ee_env: PlatesEEEnv) -> None:
    for seed in range(15):
        ee_env.reset(seed=seed)
        plates = dict(ee_env.plates)
        for k in "rgb":
            obs, _ = ee_env.reset(
                seed=seed, options={"ee_position": plates[k], "hand_enter_step": None}
            )
            assert np.linalg.norm(obs[19:22] - plates[k]) < 0.01
            holds = truth(ee_env, obs)
            assert holds[f"psi_{k}"]
            assert not holds["hand_in_sight"]


def test_hand_enters_at_its_step_and_stays_in_the_box(ee_env: PlatesEEEnv) -> None:
    obs, info = ee_env.reset(seed=5, options={"hand_enter_step": 12})
    seen = []
    for t in range(1, 101):
        obs, _, _, truncated, info = ee_env.step(np.zeros(3, dtype=np.float32))
        in_box = bool(np.all((obs[16:19] > SIGHT_LOW) & (obs[16:19] < SIGHT_HIGH)))
        assert in_box == (t >= 12) == info["hand_in_sight"] == truth(ee_env, obs)["hand_in_sight"]
        if in_box:
            seen.append(obs[16:19].copy())
        assert truncated == (t == 100)  # the thesis' 100-step episodes
    path = np.stack(seen)
    assert np.ptp(path, axis=0).max() > 0.02, "the hand should move about inside the box"
    assert np.linalg.norm(np.diff(path, axis=0), axis=1).max() < 0.5 * 0.05


def test_hand_sometimes_stays_away_by_default() -> None:
    env = PlatesEEEnv()
    try:
        env.reset(seed=0)
        enters = [env.hand.enter_step for _ in range(60) if env.reset() is not None]
    finally:
        env.close()
    assert any(e is None for e in enters) and any(e is not None for e in enters)


def test_ee_velocity_moves_the_end_effector(ee_env: PlatesEEEnv) -> None:
    obs, _ = ee_env.reset(seed=1, options={"ee_position": (0.5, 0.0, 0.3)})
    nxt, *_ = ee_env.step(np.array([1.0, 0.0, -1.0], dtype=np.float32))
    np.testing.assert_allclose(nxt[19:22] - obs[19:22], [0.025, 0.0, -0.025], atol=3e-3)


def test_joint_velocity_integrates_kinematically() -> None:
    env = PlatesEnv(max_joint_velocity=1.0)
    try:
        obs, _ = env.reset(seed=0)
        action = np.zeros(7, dtype=np.float32)
        action[0], action[3] = 1.0, -0.5
        nxt, *_ = env.step(action)
        np.testing.assert_allclose(nxt[0:7] - obs[0:7], 0.05 * action, atol=1e-6)
        assert not np.allclose(nxt[19:22], obs[19:22])
        with pytest.raises(WorldError):
            env.step(np.zeros(3, dtype=np.float32))
    finally:
        env.close()


def test_close_disconnects_the_physics_client() -> None:
    env = PlatesEnv()
    client = env.scene.client
    assert p.getConnectionInfo(physicsClientId=client)["isConnected"]
    env.close()
    assert not p.getConnectionInfo(physicsClientId=client)["isConnected"]
    env.close()  # idempotent


def test_render_is_a_picture(ee_env: PlatesEEEnv) -> None:
    env = PlatesEEEnv(render_mode="rgb_array")
    try:
        env.reset(seed=0)
        img = env.render()
    finally:
        env.close()
    assert img is not None and img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10  # not a blank frame
