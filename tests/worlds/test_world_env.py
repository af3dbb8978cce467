"""The world layer's env: observations of every kind become state vectors, the episode is
handled as declared, and a world made from a file is a Gymnasium env like any other."""

from __future__ import annotations

import pickle
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from skillbank.automata import to_fspa
from skillbank.errors import WorldError
from skillbank.sim import FSPAEnv, fspa_env_factory
from skillbank.spec import parse
from skillbank.worlds import World, WorldDefinition, WorldEnv, get_world

POINT: dict[str, Any] = {
    "id": "test/Point-v0",
    "entry_point": "world_envs:DictEnv",
    "episode_steps": 6,
    "observation": {"keys": ["pos", "goal"]},
    "fields": {"pos": [0, 2], "goal": [2, 4]},
    "constants": {"A": [0.3, -0.3], "R": 0.1},
    "predicates": {"near_a": "norm(pos - A) < R", "at_goal": "norm(pos - goal) < 0.1"},
}
CORRIDOR: dict[str, Any] = {
    "id": "test/Corridor-v0",
    "entry_point": "world_envs:CorridorEnv",
    "episode_steps": 20,
    "observation": {"grid": [3, 4]},
    "fields": {"row": 0, "col": 1},
    "predicates": {"end": "row > 1.5 & col > 2.5", "right": "col > 2.5"},
}


def _world(doc: dict[str, Any], **changes: Any) -> World:
    return World(WorldDefinition.from_mapping({**doc, **changes}))


def test_a_dict_observation_is_its_entries_then_the_constants() -> None:
    env = _world(POINT).make()
    state, _ = env.reset(seed=3)
    raw = env.inner.unwrapped._obs()
    assert state.dtype == np.float32 and state.shape == (7,)
    np.testing.assert_allclose(state, [*raw["pos"], *raw["goal"], 0.3, -0.3, 0.1], rtol=1e-6)
    assert env.observation_space.contains(state)
    # the constants' bounds are their values
    np.testing.assert_array_equal(env.observation_space.low[4:], np.float32([0.3, -0.3, 0.1]))


def test_a_discrete_observation_is_its_row_major_coordinates() -> None:
    env = _world(CORRIDOR).make()
    state, info = env.reset(seed=0)
    assert list(state) == [0.0, 0.0] and info["state_index"] == 0
    state, *_, info = env.step(0)
    assert list(state) == [0.0, 1.0] and info["state_index"] == 1
    state, *_, info = env.step(1)
    assert list(state) == [1.0, 1.0] and info["state_index"] == 5
    states = env.enumerate_states()
    assert states is not None and states.shape == (12, 2)
    assert list(states[7]) == [1.0, 3.0]


def test_termination_ignore_keeps_stepping_and_end_stops_the_episode() -> None:
    path = [0, 0, 0, 1, 1]  # right x3, down x2: the last cell on the fifth step
    for mode, ends in (("ignore", False), ("end", True)):
        env = _world(CORRIDOR, termination=mode).make()
        env.reset(seed=0)
        for a in path:
            _, _, terminated, truncated, info = env.step(a)
        assert terminated is ends and not truncated
        assert info.get("env_terminated", False) is (not ends)


def test_the_episode_is_truncated_after_episode_steps() -> None:
    env = _world(POINT).make(episode_steps=3)
    env.reset(seed=0)
    flags = [env.step(np.zeros(2, np.float32))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_a_box_observation_passes_through_unchanged() -> None:
    world = World(
        WorldDefinition.from_mapping(
            {
                "id": "test/Car-v0",
                "env": "MountainCarContinuous-v0",
                "episode_steps": 50,
                "fields": {"x": 0, "v": 1},
                "predicates": {"top": "x > 0.45"},
            }
        )
    )
    env = world.make()
    state, _ = env.reset(seed=1)
    raw = gym.make("MountainCarContinuous-v0")
    want, _ = raw.reset(seed=1)
    np.testing.assert_array_equal(state, want)
    assert env.observation_space == raw.observation_space
    assert world.package_versions["gymnasium"] == gym.__version__


def test_label_functions_give_predicates_their_robustness() -> None:
    doc = {**POINT, "labels": {"function": "world_envs:door_labels", "predicates": ["door_open"]}}
    world = _world(doc)
    assert world.signature.predicate_names == ("at_goal", "door_open", "near_a")
    env = world.make()
    state, _ = env.reset(seed=5)
    assert state.shape == (8,)  # 4 observed, 1 label, 3 constants
    assert state[4] == pytest.approx(state[0] - 0.2, abs=1e-6)
    fspa = to_fspa(parse("F door_open", world.signature), world.signature)
    wrapped = FSPAEnv(env, fspa)
    for seed in range(5):
        obs, info = wrapped.reset(seed=seed)
        assert info["d_robustness"] == pytest.approx(obs[0] - 0.2, abs=1e-6)
        assert obs[0] <= 0.2  # a start where the door is open is decided by s_0: redrawn


def test_a_declared_reset_places_curriculum_starts() -> None:
    world = _world(POINT, training={"reset": "world_envs:place_near"})
    env = world.make()
    assert env.curriculum_capable
    state, _ = env.reset(seed=0, options={"start_near": lambda s: s[:, 0] > 0, "start_radius": 0.1})
    np.testing.assert_array_equal(state[:2], [0.0, 0.0])
    assert not _world(POINT).make().curriculum_capable


def test_a_world_is_registered_with_gymnasium_under_its_id() -> None:
    world = get_world(WorldDefinition.from_mapping({**POINT, "id": "test/Registered-v0"}))
    env = gym.make("test/Registered-v0")
    assert isinstance(env.unwrapped, WorldEnv) and env.unwrapped.world_id == world.id
    state, _ = env.reset(seed=0)
    assert state.shape == (7,)


def test_check_env_passes_on_each_kind_of_world() -> None:
    for doc in (POINT, CORRIDOR):
        world = _world(doc)
        check_env(world.make(), skip_render_check=True)
        spec = "F " + world.signature.predicate_names[0]
        fspa = to_fspa(parse(spec, world.signature), world.signature)
        check_env(FSPAEnv(world.make(), fspa), skip_render_check=True)


def test_factories_carry_the_definition_to_other_processes() -> None:
    world = get_world(WorldDefinition.from_mapping({**CORRIDOR, "id": "test/Carried-v0"}))
    factory = fspa_env_factory(world.id, "F end")
    copy = pickle.loads(pickle.dumps(factory))
    env = copy()
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2 + env.automaton.encoding_dim,)  # row, col, the automaton's code


def test_the_built_in_worlds_keep_their_fingerprints() -> None:
    """A built-in world's identity is part of every stored skill of it: a change to a built-in
    definition that changes behaviour must show here."""
    assert get_world("grid").fingerprint == (
        "012d26624aed92b53c0fc5e003583b7d3c38ef8bd84bed50e040f3480e913ed4"
    )
    assert get_world("plates").fingerprint == (
        "62646b309e893507cef7388ff8182d191c65f3be03a4977018f6689cc2e1eda8"
    )
    assert get_world("plates_ee").fingerprint == (
        "e0ca2b9bec5bf2c4c849c10a3acb8fc2a427d4af0ae051a2af72902f1becc66f"
    )


def test_the_fingerprint_follows_behaviour_not_wording() -> None:
    base = _world(POINT).fingerprint
    assert _world(POINT, description="another text").fingerprint == base
    spaced = {**POINT["predicates"], "near_a": "norm(pos-A)<R"}
    assert _world(POINT, predicates=spaced).fingerprint == base
    assert _world(POINT, constants={"A": [0.3, -0.2], "R": 0.1}).fingerprint != base
    assert _world(POINT, episode_steps=7).fingerprint != base
    assert _world(POINT, termination="end").fingerprint != base
    assert _world(POINT, kwargs={"speed": 0.2}).fingerprint != base


def test_unknown_worlds_name_close_matches_and_how_to_add_one() -> None:
    with pytest.raises(WorldError) as info:
        get_world("skillbank/GridWorld-v1")
    assert "did you mean 'skillbank/GridWorld-v0'" in str(info.value)
    assert "SKILLBANK_WORLD_PATH" in str(info.value)


def test_an_aid_the_world_cannot_support_is_switched_off_and_said(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Hindsight needs goal fields and the reverse curriculum a reset to chosen states: on a
    world without them training goes on without the aid, and the log says which is off."""
    from skillbank.skills.config import SACConfig
    from skillbank.skills.skill import train_skill

    world = get_world(WorldDefinition.from_mapping({**POINT, "id": "test/NoAids-v0"}))
    config = SACConfig(
        budget=64,
        learning_starts=32,
        horizon=6,
        net_arch=(16,),
        batch_size=16,
        eval_episodes=2,
        hindsight=2,
        curriculum=True,
    )
    with caplog.at_level("WARNING"):
        skill = train_skill(world.id, "F near_a", config)
    assert skill.world_id == "test/NoAids-v0"
    assert "declares no goal fields: hindsight relabelling is off" in caplog.text
    assert "reverse curriculum is off" in caplog.text


def test_an_env_s_own_exact_model_reads_the_world_s_constants() -> None:
    """The grid world's model, in a world that adds a constant: the cells' state vectors
    carry it, so tabular training and exact reports read the predicates as rollouts do."""
    from skillbank.skills.config import TabularQConfig
    from skillbank.skills.skill import train_skill

    grid = get_world("grid").definition.to_json()
    doc = {
        **{k: grid[k] for k in ("entry_point", "episode_steps", "episode_steps_kwarg")},
        "id": "test/GridWithHome-v0",
        "observation": {"size": 2},
        "fields": grid["fields"],
        "constants": {"HOME": [3.0, 4.0]},
        "predicates": {"home": "norm(x - HOME[0]) + norm(y - HOME[1]) < 0.5"},
        "model": {"source": "exact_model"},
    }
    world = get_world(WorldDefinition.from_mapping(doc))
    model = world.make().exact_model()
    assert model.cell_obs.shape == (80, 4)
    np.testing.assert_array_equal(model.cell_obs[:, 2:], np.float32([[3.0, 4.0]] * 80))
    skill = train_skill(world.id, "F home", TabularQConfig(n_updates=100_000, eval_episodes=20))
    assert skill.record.eval_success_rate > 0.5
