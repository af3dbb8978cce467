"""A downloaded policy takes the world's own observations (a Dict, a Discrete index, a Box
with the world's constants added) as its env returns them, and the world layer's state
vectors alike."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from skillbank.acceptance import Acceptance
from skillbank.automata import to_fspa
from skillbank.compose.package import PolicyComponent, write_policy_bundle
from skillbank.errors import ArtifactError, ShapeError
from skillbank.runtime import load_policy
from skillbank.skills.critics import MLPQCritic, TabularCritic
from skillbank.spec import parse
from skillbank.worlds import World, WorldDefinition

sys.path.insert(0, str(Path(__file__).parents[1] / "worlds"))  # world_envs

CORRIDOR = {
    "id": "test/LayoutCorridor-v0",
    "entry_point": "world_envs:CorridorEnv",
    "episode_steps": 20,
    "observation": {"grid": [3, 4]},
    "fields": {"row": 0, "col": 1},
    "predicates": {"end": "row > 1.5 & col > 2.5", "right": "col > 2.5"},
}
POINT = {
    "id": "test/LayoutPoint-v0",
    "entry_point": "world_envs:DictEnv",
    "episode_steps": 6,
    "observation": {"keys": ["pos", "goal"]},
    "fields": {"pos": [0, 2], "goal": [2, 4]},
    "constants": {"A": [0.3, -0.3], "R": 0.1},
    "predicates": {"near_a": "norm(pos - A) < R"},
}


def _policy(tmp_path: Path, world: World, spec: str, critic: Any, labels: Any = None) -> Any:
    env = world.make()
    fspa = to_fspa(parse(spec, world.signature), world.signature)
    path = tmp_path / "policy.zip"
    write_policy_bundle(
        path,
        formula="s",
        acceptance=Acceptance.var(0),
        method="max",
        alpha=1.0,
        world_id=world.id,
        action_space={"type": "discrete", "n": 2},
        components=[PolicyComponent("s", 1, fspa, critic(fspa))],
        observation_layout=env.layout.to_json(),
    )
    return load_policy(path, labels=labels) if labels else load_policy(path), env


def test_a_discrete_world_s_policy_takes_the_env_s_own_index(tmp_path: Path) -> None:
    world = World(WorldDefinition.from_mapping(CORRIDOR))
    rng = np.random.default_rng(0)

    def critic(fspa: Any) -> TabularCritic:
        table = rng.normal(size=(12, fspa.n_states, 2)).astype(np.float32)
        return TabularCritic(table, 3, 4, "y_major")

    policy, env = _policy(tmp_path, world, "F end", critic)
    raw = env.inner  # the user's own env: Discrete indices
    index, _ = raw.reset(seed=0)
    state, _ = env.reset(seed=0)
    policy.reset(index)
    twin = load_policy(tmp_path / "policy.zip")
    twin.reset(state)  # the world layer's state vector reads the same
    for _ in range(8):
        action = policy.act(index)
        assert action == twin.act(state)
        index, *_ = raw.step(int(action))
        state = np.float32(divmod(index, 4))
    assert policy.satisfied[0] == twin.satisfied[0]
    batch = np.array([0, 5, 11])  # a batch of indices, as a vector env gives them
    policy.reset(batch)
    assert policy.act(batch).shape == (3,)
    assert list(policy.satisfied) == [False, False, True]


def test_a_dict_world_s_policy_reads_the_entries_and_adds_the_constants(
    tmp_path: Path,
) -> None:
    world = World(WorldDefinition.from_mapping(POINT))
    policy, env = _policy(tmp_path, world, "F near_a", lambda f: _mlp_critic(f, 7))
    state, _ = env.reset(seed=4)
    raw = env.inner.unwrapped._obs()
    policy.reset(raw)
    assert policy.act(raw).shape == ()
    q_raw = policy.q_values(raw, policy.automaton_states)
    q_state = policy.q_values(state, policy.automaton_states)
    np.testing.assert_allclose(q_raw, q_state, rtol=1e-6)
    batch = {k: np.stack([v, v]) for k, v in raw.items()}  # a vector env's Dict
    policy.reset(batch)
    assert policy.act(batch).shape == (2,)
    with pytest.raises(ShapeError, match="lacks the entries"):
        policy.act({"pos": raw["pos"]})


def test_a_policy_whose_world_has_labels_needs_the_function(tmp_path: Path) -> None:
    doc = {**POINT, "labels": {"function": "world_envs:door_labels", "predicates": ["door"]}}
    world = World(WorldDefinition.from_mapping(doc))
    with pytest.raises(ArtifactError, match=r"predicates \['door'\] with a label function"):
        _policy(tmp_path, world, "F door", lambda f: _mlp_critic(f, 8))
    from world_envs import door_labels

    policy, env = _policy(tmp_path, world, "F door", lambda f: _mlp_critic(f, 8), door_labels)
    raw = env.inner.unwrapped._obs()
    policy.reset(raw)
    assert policy.act(raw).shape == ()


def _mlp_critic(fspa: Any, obs_dim: int) -> MLPQCritic:
    torch.manual_seed(0)
    return MLPQCritic(obs_dim, int(fspa.encoding_dim), 2, [16])


def test_validation_gives_a_label_world_s_policy_its_function_from_the_catalog(
    tmp_path: Path,
) -> None:
    """The server validates policies of worlds with label functions: the function comes from
    the world its operator configured, never from the policy's bundle."""
    from skillbank.compose.validate_rollouts import rollout_chunk
    from skillbank.worlds import get_world

    doc = {
        **POINT,
        "id": "test/LabelledPoint-v0",
        "labels": {"function": "world_envs:door_labels", "predicates": ["door"]},
    }
    world = get_world(WorldDefinition.from_mapping(doc))
    from world_envs import door_labels

    _policy(tmp_path, world, "F door", lambda f: _mlp_critic(f, 8), door_labels)
    episodes = rollout_chunk((tmp_path / "policy.zip").read_bytes(), [0, 1, 2], 3, keep=1)
    assert [e.seed for e in episodes] == [0, 1, 2]
    assert all(e.length >= 1 for e in episodes)


def test_a_trained_skill_s_policy_carries_its_layout_and_takes_the_env_s_index() -> None:
    """From training to the downloaded policy on FrozenLake: the policy acts on the env's own
    Discrete index, as the world layer's state vector."""
    import gymnasium as gym

    from skillbank.compose.package import skill_policy_bytes
    from skillbank.skills.config import TabularQConfig
    from skillbank.skills.skill import to_bundle, train_skill
    from skillbank.worlds import get_world

    lake = Path(__file__).parents[2] / "examples" / "worlds" / "frozen_lake.toml"
    world = get_world(str(lake), files=True)
    skill = train_skill(world.id, "F ne", TabularQConfig(n_updates=200_000, eval_episodes=10))
    policy = load_policy(skill_policy_bytes(to_bundle(skill, "lake_ne")))
    assert policy.layout.kind == "discrete" and policy.layout.grid == (8, 8)
    env = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True)
    index, _ = env.reset(seed=0)
    policy.reset(index)
    table = world.make().enumerate_states()
    assert table is not None
    for _ in range(5):
        by_index = policy.q_values(index, policy.automaton_states)
        by_state = policy.q_values(table[index][None, :], policy.automaton_states)
        np.testing.assert_array_equal(by_index, by_state)
        index, *_ = env.step(int(policy.act(index)))
