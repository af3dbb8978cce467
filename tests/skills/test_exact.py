"""Value iteration and exact success probabilities on the grid world's model."""

from __future__ import annotations

import numpy as np
import pytest
from skills_cases import PHI_1, PHI_2, grid_augmented, grid_fspa

from skillbank.errors import ConfigError, ShapeError
from skillbank.sim.gridworld import GridWorldEnv, build_grid_model
from skillbank.skills.exact import (
    augment,
    greedy_policy,
    optimal_success_probability,
    state_visitation,
    success_probability,
    success_values,
    value_iteration,
)

B_CELL = (2, 7)


def _manhattan_to_b(cell_obs: np.ndarray) -> np.ndarray:
    xy = cell_obs.astype(np.int64)
    return np.abs(xy[:, 0] - B_CELL[0]) + np.abs(xy[:, 1] - B_CELL[1])


def test_deterministic_reach_value_is_discount_to_the_distance() -> None:
    """Without slip, ``V*(s, q0) = gamma^(d(s, b) - 1)``: the reward comes on entering b."""
    aug = grid_augmented(PHI_2, slip=0.0)
    vi = value_iteration(aug, 0.95)
    dist = _manhattan_to_b(aug.cell_obs)
    away = dist > 0
    q0 = aug.initial_q[away]
    np.testing.assert_allclose(
        vi.values()[np.flatnonzero(away), q0], 0.95 ** (dist[away] - 1), atol=1e-8
    )
    assert np.all(vi.q_table[:, aug.terminal] == 0.0)


def test_value_iteration_satisfies_the_bellman_equation() -> None:
    """Check Q* against the augmented Bellman equation written out state by state."""
    aug = grid_augmented(PHI_1)
    fspa = grid_fspa(PHI_1)
    vi = value_iteration(aug, 0.95)
    v = vi.values()
    rng = np.random.default_rng(0)
    for _ in range(25):
        s, a = int(rng.integers(80)), int(rng.integers(5))
        q = int(rng.choice(fspa.non_terminal_states()))
        expected = 0.0
        for s2 in np.flatnonzero(aug.P[s, a]):
            obs = aug.cell_obs[s2].astype(np.float64)
            q2 = fspa.step(q, obs)
            r = float(fspa.reward(np.array([q]), obs[None, :])[0])
            cont = 0.0 if fspa.is_terminal(q2) else v[s2, q2]
            expected += aug.P[s, a, s2] * (r + 0.95 * cont)
        assert vi.q_table[s, q, a] == pytest.approx(expected, abs=1e-8)
    assert vi.residual < 1e-9


@pytest.mark.parametrize("horizon", [0, 3, 8, 14])
def test_deterministic_optimal_success_is_the_share_of_cells_in_reach(horizon: int) -> None:
    aug = grid_augmented(PHI_2, slip=0.0)
    dist = _manhattan_to_b(aug.cell_obs)
    expected = float(np.mean(dist <= horizon))
    assert optimal_success_probability(aug, horizon) == pytest.approx(expected, abs=1e-12)
    policy = greedy_policy(value_iteration(aug, 0.95).q_table)
    assert success_probability(policy, aug, horizon) == pytest.approx(expected, abs=1e-12)


def test_a_policy_that_stays_never_succeeds_from_outside() -> None:
    aug = grid_augmented(PHI_2, slip=0.0)
    stay = np.full((aug.n_cells, aug.n_q), 4)
    assert success_probability(stay, aug, 50) == pytest.approx(1 / 80)


def test_success_probability_matches_sampled_episodes() -> None:
    """The DP against episodes of the real environment, stepped with the FSPA."""
    spec, horizon, n = PHI_1, 14, 1500
    aug = grid_augmented(spec)
    fspa = grid_fspa(spec)
    policy = greedy_policy(value_iteration(aug, 0.95).q_table)
    exact = success_probability(policy, aug, horizon)
    env = GridWorldEnv()
    model = env.exact_model()
    wins = 0
    for episode in range(n):
        obs, _ = env.reset(seed=episode)
        q = fspa.step(fspa.initial, obs.astype(np.float64))
        for _ in range(horizon):
            if fspa.is_terminal(q):
                break
            obs, *_ = env.step(int(policy[model.obs_index(obs), q]))
            q = fspa.step(q, obs.astype(np.float64))
        wins += bool(fspa.is_accepting(q))
    sigma = np.sqrt(exact * (1 - exact) / n)
    assert 0.05 < exact < 0.95  # a horizon where the figure is informative
    assert abs(wins / n - exact) < 4 * sigma


def test_optimal_bounds_every_policy(seed_spec: str) -> None:
    aug = grid_augmented(seed_spec)
    rng = np.random.default_rng(1)
    best = optimal_success_probability(aug, 12)
    for _ in range(5):
        policy = rng.integers(0, 5, size=(aug.n_cells, aug.n_q))
        assert success_probability(policy, aug, 12) <= best + 1e-12
    per_state = success_values(aug, 12)
    assert np.all((per_state >= -1e-12) & (per_state <= 1 + 1e-12))


def test_visitation_follows_the_deterministic_path() -> None:
    aug = grid_augmented(PHI_2, slip=0.0)
    policy = greedy_policy(value_iteration(aug, 0.95).q_table)
    start = np.zeros(aug.n_cells)
    start[0] = 1.0  # cell (0, 0): 9 moves to b = (2, 7)
    visits = state_visitation(policy, aug, 200, start)
    assert visits.sum() == pytest.approx(10.0)  # s_0 .. s_9, the last one on b
    assert set(np.unique(np.round(visits, 12))) <= {0.0, 1.0}


def test_bad_inputs_are_refused() -> None:
    aug = grid_augmented(PHI_2)
    with pytest.raises(ConfigError, match="discount"):
        value_iteration(aug, 1.0)
    with pytest.raises(ShapeError, match="policy must have shape"):
        success_probability(np.zeros((80, 9), dtype=int), aug, 5)
    with pytest.raises(ShapeError, match="distribution"):
        success_probability(np.zeros((80, aug.n_q), dtype=int), aug, 5, np.ones(80))


def test_model_and_env_agree_on_cell_numbering() -> None:
    model = build_grid_model()
    assert model.cell_index(3, 7) == 7 * 8 + 3
    np.testing.assert_array_equal(model.cell_obs[7 * 8 + 3], [3, 7])


def test_product_optimum_bounds_the_max_of_the_components() -> None:
    """THEORY sec 4: ``Q*_and(s, a, (q1, q2)) >= max_i Q*_i(s, a, q_i)`` (AND acceptance)."""
    from skillbank.acceptance import Acceptance
    from skillbank.automata.product import product

    fspas = [grid_fspa(PHI_1), grid_fspa(PHI_2)]
    prod = product(fspas, Acceptance.all(2))
    model = build_grid_model()
    q_prod = value_iteration(augment(model, prod), 0.95).q_table
    q_each = [value_iteration(grid_augmented(spec), 0.95).q_table for spec in (PHI_1, PHI_2)]
    gaps = []
    for p in range(prod.n_states):
        if prod.is_terminal(p):
            continue
        parts = prod.component_states(p)
        best = np.max([q_each[i][:, parts[i]] for i in prod.relevant(p)], axis=0)
        assert np.all(q_prod[:, p] >= best - 1e-9)
        gaps.append(float((q_prod[:, p] - best).max()))
    # The bound is strict here (the product collects both skills' rewards): max is no optimum.
    assert max(gaps) > 0.1


def _dense_success_values(aug, horizon, policy=None):  # type: ignore[no-untyped-def]
    """The success recursion step by step with dense sums over every cell (no shortcut)."""
    cells = np.arange(aug.n_cells)[None, :]
    values = np.tile(aug.accepting.astype(np.float64)[None, :], (aug.n_cells, 1))
    term_next = aug.terminal[aug.next_q]
    acc_next = aug.accepting[aug.next_q].astype(np.float64)
    for _ in range(horizon):
        w = np.where(term_next, acc_next, values[cells, aug.next_q])  # (q, t)
        q_sa = np.einsum("sat,qt->sqa", aug.P, w)
        if policy is None:
            values = q_sa.max(axis=2)
        else:
            values = np.take_along_axis(q_sa, policy[:, :, None], axis=2)[:, :, 0]
    return values


@pytest.mark.parametrize("slip", [0.0, 0.2])
def test_expectations_over_successors_and_fixed_points_give_the_dense_figures(
    slip: float,
) -> None:
    aug = grid_augmented(PHI_1, slip=slip)
    rng = np.random.default_rng(0)
    w = rng.random((aug.n_q, aug.n_cells))
    dense = np.einsum("sat,qt->qsa", aug.P, w)
    np.testing.assert_allclose(aug.successors.expect(w), dense, rtol=0, atol=1e-14)
    policy = rng.integers(0, aug.n_actions, size=(aug.n_cells, aug.n_q))
    np.testing.assert_allclose(
        aug.successors.under(policy).expect(w),
        np.take_along_axis(dense.transpose(1, 0, 2), policy[..., None], axis=2)[..., 0],
        rtol=0,
        atol=1e-14,
    )
    # horizons far past the point where the recursion stops changing, and short ones
    for horizon in (1, 7, 20, 400):
        for pol in (None, policy):
            np.testing.assert_allclose(
                success_values(aug, horizon, pol),
                _dense_success_values(aug, horizon, pol),
                rtol=0,
                atol=1e-12,
            )
