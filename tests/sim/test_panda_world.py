"""The panda-gym world (``panda/Reach-v3``, a built-in when panda-gym is installed): its
definition, the state vectors through the world layer, episode handling, reachability of the
targets, the reset to chosen states, and the zoo's panda skills."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

pytest.importorskip("panda_gym")

import skillbank.sim  # noqa: F401  (registers the worlds)
from skillbank.runtime import load_policy
from skillbank.sim.panda import (
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    random_start,
    start_near,
)
from skillbank.skills.bundle import load_bundle
from skillbank.spec import Atom, compile_atoms
from skillbank.worlds import get_world, known_worlds
from skillbank.worlds.env import WorldEnv
from skillbank.zoo import zoo_entries

pytestmark = pytest.mark.pybullet
WORLD = "panda/Reach-v3"
TARGETS = {
    "A": (0.10, 0.15, 0.10),
    "B": (0.10, -0.15, 0.10),
    "C": (-0.10, 0.00, 0.25),
}
ZOO = {
    "panda_reach_a": "F near_a",
    "panda_reach_b": "F near_b",
    "panda_reach_c": "F near_c",
    "panda_a_then_b": "F(near_a & F near_b)",
}


@pytest.fixture
def env() -> Iterator[WorldEnv]:
    made = gym.make(WORLD).unwrapped
    assert isinstance(made, WorldEnv)
    yield made
    made.close()


def truth(world: WorldEnv, state: np.ndarray[Any, Any]) -> dict[str, bool]:
    names = world.signature.predicate_names
    atoms = compile_atoms([Atom(n) for n in names], world.signature)
    values = atoms.truth(np.asarray(state, dtype=np.float64))
    return dict(zip(names, (bool(v) for v in values), strict=True))


def drive_to(world: WorldEnv, target: np.ndarray[Any, Any], steps: int) -> np.ndarray[Any, Any]:
    """A proportional controller on the end effector, through the world layer."""
    state, _ = world.reset(seed=0)
    for _ in range(steps):
        state, *_ = world.step(np.clip((target - state[:3]) / 0.05, -1.0, 1.0))
    return state


def test_the_world_is_built_in_with_its_alias() -> None:
    world = get_world("panda")
    assert world.id == WORLD and world.source == "built-in"
    assert WORLD in [w.id for w in known_worlds()]
    definition = world.definition
    assert definition.env == "PandaReach-v3" and definition.imports == ("panda_gym",)
    assert dict(definition.kwargs) == {"control_type": "ee"}
    assert definition.termination == "ignore"
    assert world.package_versions["panda-gym"].startswith("3.")
    capabilities = world.capabilities()
    assert capabilities["curriculum_reset"] and not capabilities["goal_relabelling"]


def test_signature_fields_and_constants() -> None:
    world = get_world(WORLD)
    sig = world.signature
    assert sig.dim == 6 + 9
    assert dict(sig.field_slots) == {
        "p_ee": (0, 3),
        "v_ee": (3, 6),
        "A": (6, 9),
        "B": (9, 12),
        "C": (12, 15),
    }
    assert dict(world.definition.constants) == TARGETS
    assert set(sig.predicate_names) == {"near_a", "near_b", "near_c"}
    points = np.array(list(TARGETS.values()))
    gaps = np.linalg.norm(points[:, None] - points[None, :], axis=2) + np.eye(3)
    assert gaps.min() >= 0.15


def test_a_step_gives_the_observation_with_the_constants_appended(env: WorldEnv) -> None:
    state, _ = env.reset(seed=3)
    assert state.shape == (15,) and env.observation_space.contains(state)
    state, _, terminated, truncated, _ = env.step(np.array([0.5, -0.5, 0.2], np.float32))
    raw = env.inner.unwrapped._get_obs()
    np.testing.assert_allclose(state[:6], raw["observation"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(state[6:], np.concatenate(list(TARGETS.values())), atol=1e-6)
    assert not terminated and not truncated


def test_the_envs_own_termination_is_ignored_and_episodes_end_at_50_steps(env: WorldEnv) -> None:
    env.reset(seed=0)
    task = env.inner.unwrapped.task
    task.goal = env.inner.unwrapped.robot.get_ee_position().copy()  # the env's goal: reached
    _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
    assert info.get("env_terminated") is True and not terminated and not truncated
    for _ in range(48):
        assert not env.step(np.zeros(3, np.float32))[3]
    assert env.step(np.zeros(3, np.float32))[3]  # step 50 truncates


def test_check_env_passes(env: WorldEnv) -> None:
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize(("name", "predicate"), [("A", "near_a"), ("B", "near_b"), ("C", "near_c")])
def test_every_target_is_reachable(env: WorldEnv, name: str, predicate: str) -> None:
    state = drive_to(env, np.array(TARGETS[name]), steps=15)
    holds = truth(env, state)
    assert holds[predicate] and sum(holds.values()) == 1, holds
    assert not any(truth(env, env.reset(seed=0)[0]).values())  # panda-gym's start is on none


def test_start_near_places_the_end_effector_near_a_passing_target(env: WorldEnv) -> None:
    a = np.array(TARGETS["A"])

    def near_a(states: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        return np.asarray(np.linalg.norm(states[:, 0:3] - states[:, 6:9], axis=1) < 0.05)

    rng = np.random.default_rng(0)
    for radius in (0.0, 0.1, 0.3):
        env.reset(seed=0)
        ee = start_near(env.inner, near_a, radius, rng)["observation"][:3]
        assert np.linalg.norm(ee - a) <= 0.05 + radius + 0.01
        assert np.all(ee >= WORKSPACE_LOW - 0.01) and np.all(ee <= WORKSPACE_HIGH + 0.01)
    # through the world's reset options, as the reverse curriculum asks for it
    state, _ = env.reset(seed=1, options={"start_near": near_a, "start_radius": 0.0})
    assert truth(env, state)["near_a"]


def test_start_near_leaves_the_start_when_no_state_passes(env: WorldEnv) -> None:
    before, _ = env.reset(seed=0)
    obs = start_near(env.inner, lambda s: np.zeros(len(s), bool), 0.2, np.random.default_rng(0))
    np.testing.assert_allclose(obs["observation"], before[:6], atol=1e-6)


def test_random_starts_are_spread_and_clear_of_the_targets(env: WorldEnv) -> None:
    rng = np.random.default_rng(0)
    points = np.array(list(TARGETS.values()))
    starts = []
    for _ in range(10):
        env.reset(seed=0)
        starts.append(random_start(env.inner, rng)["observation"][:3])
    starts_arr = np.array(starts)
    distances = np.linalg.norm(starts_arr[:, None] - points[None], axis=2)
    assert distances.min() >= 0.1 - 0.01
    assert np.ptp(starts_arr, axis=0).min() > 0.05  # not one start


def test_the_zoos_panda_skills_load_and_one_reaches_its_target(env: WorldEnv) -> None:
    entries = {e.name: e for e in zoo_entries(WORLD)}
    assert {n: e.spec for n, e in entries.items()} == ZOO
    for entry in entries.values():
        entry.read_verified()
        manifest = load_bundle(entry.path).manifest
        assert (manifest.name, manifest.world_id, manifest.spec) == (
            entry.name,
            WORLD,
            entry.spec,
        )
        assert entry.validation["episodes"] == 200 and entry.success is not None
        assert entry.training["command"].startswith("OMP_NUM_THREADS=1 skillbank train panda")
    from skillbank.compose.package import skill_policy_bytes

    policy = load_policy(skill_policy_bytes(load_bundle(entries["panda_reach_a"].path), 1))
    obs, _ = env.reset(seed=0)
    policy.reset(obs)
    for _ in range(env.episode_steps):
        if policy.done:
            break
        obs = env.step(policy.act(obs))[0]
    assert bool(policy.satisfied[0]) and truth(env, obs)["near_a"]
