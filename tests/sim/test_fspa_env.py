"""The FSPA-augmented MDP on the grid world: observation, reading s_0, rewards, options."""

from __future__ import annotations

import logging

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from skillbank.acceptance import Acceptance
from skillbank.automata import to_fspa
from skillbank.automata.product import product
from skillbank.errors import ConfigError, UnknownPredicateError, WorldError
from skillbank.sim import (
    FSPAEnv,
    ReverseCurriculum,
    make_fspa_env,
    world_signature,
)
from skillbank.sim.gridworld import GridWorldEnv
from skillbank.sim.transition import ProtocolTransition, TableTransition
from skillbank.spec import parse

GRID = "skillbank/GridWorld-v0"


def grid_env(spec: str, **kw: object) -> FSPAEnv:
    return make_fspa_env(GRID, spec, world_kwargs={"slip": 0.0}, **kw)  # type: ignore[arg-type]


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped")
def test_check_env_passes_for_the_wrapped_grid_world() -> None:
    check_env(make_fspa_env(GRID, "F r & F g"), skip_render_check=True)


def test_observation_is_world_obs_then_one_hot() -> None:
    env = grid_env("F r & F g")
    n = env.automaton.encoding_dim
    assert env.observation_space.shape == (2 + n,)
    np.testing.assert_array_equal(env.observation_space.low, np.zeros(2 + n))
    np.testing.assert_array_equal(env.observation_space.high[:2], [7, 9])
    np.testing.assert_array_equal(env.observation_space.high[2:], np.ones(n))
    obs, info = env.reset(seed=0, options={"cell": (0, 0)})
    assert obs.dtype == np.float32
    np.testing.assert_array_equal(obs[:2], [0, 0])
    assert obs[2:].sum() == 1.0 and obs[2 + info["fspa_state"]] == 1.0


def test_the_automaton_reads_s0_at_reset() -> None:
    env = grid_env("F r & F g")
    fspa = env.automaton
    _, info = env.reset(seed=0, options={"cell": (2, 2)})  # starts on r
    assert info["fspa_prev_state"] == fspa.initial
    assert info["fspa_state"] == fspa.step(fspa.initial, np.array([2.0, 2.0]))
    assert info["fspa_state"] != fspa.initial
    assert info["d_robustness"] > 0  # s_0 made progress


def test_a_start_decided_by_s0_is_redrawn_or_kept_when_asked(
    caplog: pytest.LogCaptureFixture,
) -> None:
    env = grid_env("F r")
    for _ in range(50):
        _, info = env.reset()
        assert not env.automaton.is_terminal(info["fspa_state"])
    kept = grid_env("F r", max_start_tries=1)
    with caplog.at_level(logging.WARNING):
        _, info = kept.reset(seed=0, options={"cell": (2, 2)})
    assert info["satisfied"] and kept.automaton.is_terminal(info["fspa_state"])
    assert "decided by s_0" in caplog.text


def test_indicator_reward_penalty_bonus_and_termination() -> None:
    env = grid_env("F r", step_penalty=0.01, terminal_bonus=5.0)
    env.reset(seed=0, options={"cell": (2, 0)})
    _, reward, terminated, truncated, info = env.step(0)  # to (2, 1): not yet
    assert reward == pytest.approx(-0.01) and not terminated and not info["satisfied"]
    _, reward, terminated, truncated, info = env.step(0)  # to (2, 2): r
    assert reward == pytest.approx(1.0 - 0.01 + 5.0)
    assert terminated and not truncated and info["satisfied"]
    assert info["d_robustness"] == pytest.approx(1.0)  # min(x - 1, 3 - x, y - 1, 3 - y) at (2, 2)


def test_dense_reward_is_the_robustness_of_d() -> None:
    env = grid_env("F g", reward_mode="dense")
    env.reset(seed=0, options={"cell": (0, 0)})
    _, reward, *_, info = env.step(3)  # to (1, 0)
    # rho(g) at (1, 0) = min(1 - 4, 6 - 1, 0 - 4, 6 - 0) = -4
    assert reward == pytest.approx(-4.0) == info["d_robustness"]


def test_entering_the_trap_terminates_unsatisfied_with_a_penalty() -> None:
    env = grid_env("G !r", trap_penalty=2.0)
    env.reset(seed=0, options={"cell": (2, 1)})
    _, reward, terminated, _, info = env.step(0)
    assert terminated and not info["satisfied"]
    assert info["fspa_state"] == env.automaton.trap
    # D(q) leaves out edges into the trap (theory sec. 3): no clause, so only the penalty
    assert reward == pytest.approx(-2.0)


def test_random_automaton_reset_reads_s0_from_the_drawn_state() -> None:
    env = grid_env("F r & F g", random_automaton_reset=True)
    fspa = env.automaton
    drawn = set()
    env.reset(seed=3)
    for _ in range(200):
        obs, info = env.reset()
        drawn.add(info["fspa_prev_state"])
        assert info["fspa_state"] == fspa.step(info["fspa_prev_state"], obs[:2].astype(float))
        assert not fspa.is_terminal(info["fspa_state"])
        assert obs[2 + info["fspa_state"]] == 1.0
    assert drawn == set(fspa.non_terminal_states())


def test_reverse_curriculum_starts_near_progress_and_widens() -> None:
    cur = ReverseCurriculum(initial_radius=1, final_radius=5, widen_episodes=10)
    assert cur.radius(0) == 1 and cur.radius(5) == 3 and cur.radius(100) == 5
    env = grid_env("F g", curriculum=cur)
    env.reset(seed=0)
    env.set_curriculum_episode(0)
    near = set()
    for _ in range(40):
        obs, _ = env.reset()
        env.set_curriculum_episode(0)
        near.add((int(obs[0]), int(obs[1])))
    # (5, 5) itself is redrawn: starting there would decide the task by s_0
    assert near == {(4, 5), (6, 5), (5, 4), (5, 6)}
    env.set_curriculum_episode(100)
    far = {tuple(int(v) for v in env.reset()[0][:2]) for _ in range(200)}
    assert max(abs(x - 5) + abs(y - 5) for x, y in far) == 5
    with pytest.raises(ConfigError):
        ReverseCurriculum(initial_radius=3, final_radius=1)


def test_curriculum_follows_the_current_automaton_state() -> None:
    cur = ReverseCurriculum(initial_radius=1, final_radius=1)
    env = grid_env("F(r & F g)", curriculum=cur, random_automaton_reset=True)
    env.reset(seed=1)
    fspa = env.automaton
    after_r = fspa.step(fspa.initial, np.array([2.0, 2.0]))
    for _ in range(100):
        obs, info = env.reset()
        x, y = int(obs[0]), int(obs[1])
        target = (5, 5) if info["fspa_prev_state"] == after_r else (2, 2)
        assert abs(x - target[0]) + abs(y - target[1]) <= 1


def test_table_and_protocol_transitions_agree_on_every_cell() -> None:
    sig = world_signature(GRID)
    states = GridWorldEnv().enumerate_states()
    for spec in ["F r & F g", "F b", "G !r", "(F r & F g) | F b", "!g U b"]:
        fspa = to_fspa(parse(spec, sig), sig)
        for mode in ("indicator", "dense"):
            table = TableTransition(fspa, states, mode, 0.1)
            slow = ProtocolTransition(fspa, mode, 0.1)
            for q in range(fspa.n_states):
                for i, s in enumerate(states):
                    assert table(q, s, i) == slow(q, s)


def test_unknown_predicate_is_refused_before_the_world_is_made(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_world(*args: object, **kwargs: object) -> None:
        raise AssertionError("the world must not be built for a bad spec")

    monkeypatch.setattr(gym, "make", no_world)
    with pytest.raises(UnknownPredicateError) as err:
        make_fspa_env(GRID, "F r & F psi_r")
    message = str(err.value)
    assert "psi_r" in message and "b, g, r" in message and "GridWorld" in message
    with pytest.raises(UnknownPredicateError) as err:
        make_fspa_env("skillbank/Plates-v0", "F psi_red")
    assert "hand_in_sight, psi_b, psi_g, psi_h, psi_r" in str(err.value)


def test_unknown_world_and_foreign_automaton_are_refused() -> None:
    with pytest.raises(WorldError, match="did you mean 'skillbank/GridWorld-v0'"):
        make_fspa_env("skillbank/GridWorld-v1", "F r")
    other = world_signature("skillbank/Plates-v0")
    fspa = to_fspa(parse("F psi_r", other), other)
    with pytest.raises(WorldError):
        FSPAEnv(GridWorldEnv(), fspa)
    with pytest.raises(ConfigError):
        grid_env("F r", reward_mode="shaped")


def test_custom_regions_need_a_matching_automaton() -> None:
    world = GridWorldEnv(regions={"home": "x < 1 & y < 1"})
    fspa = to_fspa(parse("F home", world.signature), world.signature)
    env = FSPAEnv(world, fspa)
    _, info = env.reset(seed=0, options={"cell": (1, 0)})
    _, reward, terminated, _, info = env.step(2)
    assert reward == 1.0 and terminated and info["satisfied"]


def test_curriculum_starts_that_already_made_progress_are_redrawn() -> None:
    from skillbank.sim.fspa_env import ReverseCurriculum, make_fspa_env

    curriculum = ReverseCurriculum(initial_radius=1.0, final_radius=1.0, widen_episodes=1)
    env = make_fspa_env("skillbank/GridWorld-v0", "F(r & F g)", curriculum=curriculum)
    starts = []
    for seed in range(60):
        obs, info = env.reset(seed=seed)
        starts.append((tuple(obs[:2].tolist()), info["fspa_state"]))
    # every start is within one cell of r, none on it (that would have advanced the automaton)
    assert all(q == 0 for _, q in starts)
    assert all(abs(x - 2) + abs(y - 2) == 1 for (x, y), _ in starts)


def test_a_lazy_product_steps_as_the_explored_one() -> None:
    """A lazy product grows as it is stepped: the wrapper's per-state tables grow with it, and
    the episode is the one the fully explored product gives (its states may be numbered
    differently)."""
    sig = world_signature(GRID)
    fspas = [to_fspa(parse(text, sig), sig) for text in ("F(r & F g)", "F b", "G !(x < 0)")]
    envs = [
        FSPAEnv(gym.make(GRID, slip=0.0), product(fspas, Acceptance.all(3), lazy=lazy))
        for lazy in (False, True)
    ]
    lazy_product = envs[1].automaton
    start = lazy_product.n_states
    rng = np.random.default_rng(7)
    actions = rng.integers(0, 5, size=400)
    runs = []
    for env in envs:
        env.reset(seed=3)
        steps = []
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(int(action))
            code = obs[2:]
            steps.append((obs[:2].tolist(), reward, terminated, info["satisfied"], code.sum()))
            if terminated or truncated:
                env.reset()
        runs.append(steps)
    assert runs[0] == runs[1]
    assert lazy_product.n_states > start  # it did grow while stepped
