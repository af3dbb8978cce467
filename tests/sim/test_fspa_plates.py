"""The FSPA-augmented plates worlds: scripted traverse and interrupt, curriculum, products,
agreement of the fast and the reference step, vector envs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from skillbank.automata import to_fspa
from skillbank.automata.product import Acceptance, product
from skillbank.sim import (
    FSPAEnv,
    ReverseCurriculum,
    fspa_env_factory,
    make_fspa_env,
    world_signature,
)
from skillbank.sim.transition import FSPATransition, ProtocolTransition
from skillbank.spec import parse

pytestmark = pytest.mark.pybullet
TRAVERSE = "F(psi_r & F(psi_g & F psi_b))"
INTERRUPT = "(hand_in_sight -> F psi_h) U psi_b"
EE = "skillbank/PlatesEE-v0"


def toward(obs: np.ndarray, target: np.ndarray) -> np.ndarray:
    """A proportional end-effector controller (one step covers at most 0.025 m per axis)."""
    return np.clip((target - obs[19:22]) / 0.025, -1.0, 1.0).astype(np.float32)


def plate(obs: np.ndarray, name: str) -> np.ndarray:
    start = {"r": 7, "g": 10, "b": 13}[name]
    return obs[start : start + 3].astype(np.float64)


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped")
@pytest.mark.parametrize("world_id", ["skillbank/Plates-v0", EE])
def test_check_env_passes_for_the_wrapped_plates(world_id: str) -> None:
    env = make_fspa_env(world_id, INTERRUPT)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scripted_traverse_passes_every_state_in_order(seed: int) -> None:
    env = make_fspa_env(EE, TRAVERSE)
    try:
        obs, info = env.reset(seed=seed, options={"hand_enter_step": None})
        visited = [info["fspa_state"]]
        goals = iter("rgb")
        goal = next(goals)
        terminated = truncated = False
        while not (terminated or truncated):
            if np.linalg.norm(obs[19:22] - plate(obs, goal)) < 0.02:  # the controller's own test
                goal = next(goals, goal)
            obs, reward, terminated, truncated, info = env.step(toward(obs, plate(obs, goal)))
            if info["fspa_state"] != visited[-1]:
                visited.append(info["fspa_state"])
                assert reward == 1.0  # every automaton move is progress in traverse
        assert terminated and not truncated and info["satisfied"]
        assert visited == [0, 1, 2, 3] and env.automaton.n_states == 4
        assert env.automaton.is_final(visited[-1])
    finally:
        env.close()


def drive_to_blue(env: FSPAEnv, seed: int, hand: int | None) -> tuple[list[int], dict[str, Any]]:
    obs, info = env.reset(seed=seed, options={"hand_enter_step": hand})
    states = [info["fspa_state"]]
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(toward(obs, plate(obs, "b")))
        states.append(info["fspa_state"])
        if hand is not None and info["t"] < hand:
            assert not env.automaton.is_trap(info["fspa_state"])
            assert info["fspa_state"] == states[0], "nothing is violated before the hand"
    return states, info


def test_ignoring_the_hand_leaves_interrupt_unsatisfied() -> None:
    env = make_fspa_env(EE, INTERRUPT)
    try:
        states, info = drive_to_blue(env, seed=4, hand=5)
        assert not info["satisfied"] and info["t"] == 100  # ran out of time, never accepted
        assert not any(env.automaton.is_accepting(q) for q in states)
        assert len(set(states)) > 1, "the hand's arrival must move the automaton"
        # the same controller satisfies interrupt when no hand comes
        states, info = drive_to_blue(env, seed=4, hand=None)
        assert info["satisfied"] and info["t"] < 100
    finally:
        env.close()


def test_fast_step_agrees_with_the_automaton_api() -> None:
    sig = world_signature(EE)
    world = gym.make(EE).unwrapped
    rng = np.random.default_rng(0)
    try:
        obs, _ = world.reset(seed=0, options={"hand_enter_step": 0})
        for spec in [TRAVERSE, INTERRUPT, "G !psi_g", "F (psi_h & X psi_r)"]:
            fspa = to_fspa(parse(spec, sig), sig)
            for mode in ("indicator", "dense"):
                fast = FSPATransition(fspa, mode, 0.05)
                slow = ProtocolTransition(fspa, mode, 0.05)
                for _ in range(150):
                    s = obs.astype(np.float64).copy()
                    name = "rgbh"[rng.integers(4)]
                    anchor = s[16:19] if name == "h" else plate(s, name)
                    radius = [0.0, 0.05, rng.uniform(0, 0.1)][rng.integers(3)]
                    d = rng.normal(size=3)
                    s[19:22] = anchor + radius * d / np.linalg.norm(d)  # on and off boundaries
                    for q in range(fspa.n_states):
                        assert fast(q, s) == pytest.approx(slow(q, s))
    finally:
        world.close()


def test_reverse_curriculum_places_the_end_effector_near_the_next_plate() -> None:
    cur = ReverseCurriculum(initial_radius=0.1, final_radius=0.1)
    env = make_fspa_env(EE, TRAVERSE, curriculum=cur, random_automaton_reset=True)
    try:
        env.reset(seed=0)
        for _ in range(30):
            obs, info = env.reset()
            target = {0: "r", 1: "g", 2: "b"}[info["fspa_prev_state"]]
            assert np.linalg.norm(obs[19:22] - plate(obs, target)) <= 0.1 + 0.01
    finally:
        env.close()


def test_product_automaton_is_wrapped_with_concatenated_one_hots() -> None:
    sig = world_signature(EE)
    parts = [to_fspa(parse(s, sig), sig) for s in (TRAVERSE, INTERRUPT)]
    prod = product(parts, Acceptance.all(2))
    env = FSPAEnv(gym.make(EE), prod)
    try:
        obs, info = env.reset(seed=0, options={"hand_enter_step": None})
        assert obs.shape == (22 + 4 + 4,)
        assert obs[22:].sum() == 2.0
        states = [info["fspa_state"]]
        for goal in "rgb":
            for _ in range(40):
                obs, _, terminated, _, info = env.step(toward(obs, plate(obs, goal)))
                states.append(info["fspa_state"])
                if np.linalg.norm(obs[19:22] - plate(obs, goal)) < 0.02 or terminated:
                    break
        assert terminated and info["satisfied"], "traverse & interrupt without a hand"
        assert prod.component_states(states[-1]) == (3, 2)
    finally:
        env.close()


def test_same_seed_same_wrapped_trajectory() -> None:
    def run() -> np.ndarray:
        env = make_fspa_env(EE, INTERRUPT, random_automaton_reset=True)
        try:
            env.action_space.seed(1)
            rows = [env.reset(seed=11)[0]]
            rows += [env.step(env.action_space.sample())[0] for _ in range(30)]
            return np.stack(rows)
        finally:
            env.close()

    np.testing.assert_array_equal(run(), run())


def test_sync_and_async_vector_envs_step() -> None:
    grid = fspa_env_factory("skillbank/GridWorld-v0", "F r & F g")
    sync = gym.vector.SyncVectorEnv([grid, grid])
    obs, infos = sync.reset(seed=[0, 1])
    assert obs.shape == (2, 2 + 4)
    for _ in range(5):
        obs, rewards, terminated, truncated, infos = sync.step(np.array([0, 3]))
    assert rewards.shape == (2,) and "fspa_state" in infos
    sync.close()
    plates = fspa_env_factory(EE, TRAVERSE, world_kwargs={"episode_steps": 20})
    vec = gym.vector.AsyncVectorEnv([plates, plates])
    try:
        obs, infos = vec.reset(seed=[0, 1])
        assert obs.shape == (2, 26) and not np.allclose(obs[0], obs[1])
        ended = np.zeros(2, dtype=bool)
        for _ in range(25):  # crosses the 20-step truncation: workers reset themselves
            obs, _, terminated, truncated, infos = vec.step(vec.action_space.sample())
            ended |= terminated | truncated
        assert ended.all()
        assert obs.shape == (2, 26) and infos["fspa_state"].shape == (2,)
    finally:
        vec.close()
