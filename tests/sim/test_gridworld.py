"""The grid world: Gymnasium conformance, dynamics, exact model, regions, rendering."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import skillbank.sim  # registers the worlds
from skillbank.errors import WorldError
from skillbank.sim.gridworld import HEIGHT, MOVES, WIDTH, GridWorldEnv, build_grid_model
from skillbank.worlds import WorldEnv

# chi-square quantiles at 1 - 1e-4 by degrees of freedom (a fixed seed makes the test exact;
# the level only says how unlucky a correct sampler would have to be to fail it)
CHI2_CRIT = {1: 15.14, 2: 18.42, 3: 21.11, 4: 23.51}


def test_check_env_passes() -> None:
    env = gym.make("skillbank/GridWorld-v0", render_mode="rgb_array").unwrapped
    check_env(env, skip_render_check=False)


def test_registered_id_makes_the_grid_world() -> None:
    env = gym.make("skillbank/GridWorld-v0")
    # the world layer's env, over the grid world made by the built-in definition
    assert isinstance(env.unwrapped, WorldEnv)
    assert isinstance(env.unwrapped.inner, GridWorldEnv)
    assert env.unwrapped.signature.dim == 2
    assert skillbank.sim.world_signature("skillbank/GridWorld-v0").predicate_names == (
        "b",
        "g",
        "r",
    )


def test_model_rows_are_distributions_and_follow_the_seed() -> None:
    model = GridWorldEnv().exact_model()
    assert model.P.shape == (80, 5, 80)
    np.testing.assert_allclose(model.P.sum(axis=2), 1.0)
    s = model.cell_index(3, 4)
    # up from (3, 4): commanded 0.8 plus the random draw's 0.2 / 5 that picks "up" again
    assert model.P[s, 0, model.cell_index(3, 5)] == pytest.approx(0.84)
    assert model.P[s, 0, model.cell_index(4, 4)] == pytest.approx(0.04)
    corner = model.cell_index(0, 0)
    # left and down both bump into walls: staying has 0.8 + 3 * 0.04 when "left" is commanded
    assert model.P[corner, 2, corner] == pytest.approx(0.92)
    np.testing.assert_array_equal(model.cell_obs[model.cell_index(6, 9)], [6.0, 9.0])


def test_no_slip_moves_deterministically_and_walls_stop() -> None:
    env = GridWorldEnv(slip=0.0)
    env.reset(seed=0, options={"cell": (0, 0)})
    for action, expected in [(0, (0, 1)), (2, (0, 1)), (3, (1, 1)), (1, (1, 0)), (1, (1, 0))]:
        obs, *_ = env.step(action)
        assert tuple(obs) == expected
    env.reset(options={"cell": (WIDTH - 1, HEIGHT - 1)})
    obs, *_ = env.step(0)
    assert tuple(obs) == (WIDTH - 1, HEIGHT - 1)


@pytest.mark.parametrize(("cell", "action"), [((3, 4), 0), ((0, 0), 2), ((7, 5), 3), ((2, 9), 4)])
def test_sampled_transitions_match_the_exact_model(cell: tuple[int, int], action: int) -> None:
    env = GridWorldEnv()
    model = env.exact_model()
    n = 6000
    env.reset(seed=123)
    counts = np.zeros(model.n_cells)
    for _ in range(n):
        env.reset(options={"cell": cell})
        obs, *_ = env.step(action)
        counts[model.cell_index(int(obs[0]), int(obs[1]))] += 1
    expected = model.P[model.cell_index(*cell), action]
    support = expected > 0
    assert counts[~support].sum() == 0, "a transition the model says is impossible happened"
    chi2 = float((((counts - n * expected) ** 2)[support] / (n * expected[support])).sum())
    dof = int(support.sum()) - 1
    assert chi2 < CHI2_CRIT[dof], f"chi-square {chi2:.1f} with {dof} dof"


def test_exact_model_detects_a_wrong_slip() -> None:
    # the chi-square check above must be able to fail: samples with slip 0.5 do not fit slip 0.2
    fast, model = GridWorldEnv(slip=0.5), build_grid_model(slip=0.2)
    fast.reset(seed=5)
    counts = np.zeros(model.n_cells)
    for _ in range(6000):
        fast.reset(options={"cell": (3, 4)})
        obs, *_ = fast.step(0)
        counts[model.cell_index(int(obs[0]), int(obs[1]))] += 1
    expected = model.P[model.cell_index(3, 4), 0] * 6000
    support = expected > 0
    chi2 = float((((counts - expected) ** 2)[support] / expected[support]).sum())
    assert chi2 > CHI2_CRIT[4]


def test_regions_are_the_seed_cells() -> None:
    env = GridWorldEnv()
    masks = env.region_cells()
    model = env.exact_model()
    where = {
        k: [tuple(int(v) for v in model.cell_obs[i]) for i in np.flatnonzero(m)]
        for k, m in masks.items()
    }
    assert where == {"r": [(2, 2)], "g": [(5, 5)], "b": [(2, 7)]}


def test_regions_are_configurable() -> None:
    env = GridWorldEnv(regions={"home": "x < 1 & y < 1"})
    assert env.signature.predicate_names == ("home",)
    assert np.flatnonzero(env.region_cells()["home"]).tolist() == [0]


def test_horizon_truncates_and_same_seed_same_trajectory() -> None:
    def run(seed: int) -> list[tuple[float, float]]:
        env = GridWorldEnv(horizon=30)
        obs, _ = env.reset(seed=seed)
        path = [tuple(obs)]
        for t in range(30):
            obs, _, terminated, truncated, _ = env.step(t % 5)
            path.append(tuple(obs))
            assert not terminated
            assert truncated == (t == 29)
        return path

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_start_near_goal_cells_within_radius() -> None:
    env = GridWorldEnv()
    env.reset(seed=1)

    def at_g(states: np.ndarray) -> np.ndarray:
        return np.all(states == [5.0, 5.0], axis=1)

    starts = set()
    for _ in range(200):
        obs, _ = env.reset(options={"start_near": at_g, "start_radius": 1})
        starts.add((int(obs[0]), int(obs[1])))
    assert starts == {(5, 5), (4, 5), (6, 5), (5, 4), (5, 6)}


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(WorldError):
        GridWorldEnv(slip=1.5)
    env = GridWorldEnv()
    with pytest.raises(WorldError, match="outside"):
        env.reset(options={"cell": (8, 0)})
    env.reset(seed=0)
    with pytest.raises(WorldError):
        env.step(5)


def test_render_draws_regions_and_agent() -> None:
    env = GridWorldEnv(render_mode="rgb_array")
    env.reset(seed=0, options={"cell": (0, 0)})
    img = env.render()
    assert img is not None and img.shape == (HEIGHT * 24, WIDTH * 24, 3)
    assert img.dtype == np.uint8
    # the agent's cell is bottom-left; its centre is dark
    assert img[HEIGHT * 24 - 12, 12].tolist() == [30, 30, 30]
    # the red region's cell (2, 2) is red
    row, col = (HEIGHT - 1 - 2) * 24 + 5, 2 * 24 + 5
    assert img[row, col].tolist() == [230, 80, 80]
    assert len(MOVES) == 5
