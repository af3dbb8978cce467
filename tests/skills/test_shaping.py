"""Potential-based shaping: exact invariance on the grid's model, the env's shaped reward, and
skills that keep the task reward's critic and replay."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from skills_cases import PHI_1, grid_augmented, grid_fspa

from skillbank.automata.shaping import Potential, ShapingPotential
from skillbank.errors import ConfigError
from skillbank.sim import make_fspa_env
from skillbank.sim.gridworld import build_grid_model
from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.config import DQNConfig, SACConfig, config_from_dict
from skillbank.skills.critics import TabularCritic, TwinQCritic
from skillbank.skills.exact import value_iteration
from skillbank.skills.shaped import ShapedCritic
from skillbank.skills.skill import skill_from_bundle, to_bundle, train_skill

GAMMA = 0.95
# the grid's regions are single cells, so a robustness clip of 1 would flatten the distance
# term almost everywhere; 10 cells keeps it informative
WEIGHTS = Potential(hop_weight=1.0, distance_weight=0.3, clip=10.0)


def _shaped_value_iteration(aug: object, phi: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Value iteration of the shaped MDP, written out independently of the library's solver:
    ``Q(s,q,a) = sum_s' P(s,a,s') [r(q,s') + g (1-term q') (Phi(s',q') + V(s',q'))] - Phi(s,q)``."""
    P, next_q, reward, terminal = aug.P, aug.next_q, aug.reward, aug.terminal  # type: ignore[attr-defined]
    n_s, n_a, _ = P.shape
    n_q = next_q.shape[0]
    cells = np.arange(n_s)[None, :]
    alive = ~terminal[next_q]  # (n_q, n_s')
    q_table = np.zeros((n_s, n_q, n_a))
    for _ in range(20_000):
        v = q_table.max(axis=2)  # (n_s, n_q)
        cont = reward + GAMMA * alive * (phi[cells, next_q] + v[cells, next_q])  # (n_q, n_s')
        new = np.einsum("sap,qp->sqa", P, cont) - phi[:, :, None]
        new[:, terminal, :] = 0.0
        if np.max(np.abs(new - q_table)) < tol:
            return new
        q_table = new
    raise AssertionError("shaped value iteration did not converge")


def test_shaped_critic_plus_potential_is_the_exact_optimal_critic() -> None:
    """Ng et al.'s invariance on the grid's exact model: ``Q*_shaped + Phi = Q*`` everywhere,
    so ShapedCritic over the shaped table answers the exact task critic."""
    aug = grid_augmented(PHI_1)
    fspa = grid_fspa(PHI_1)
    potential = ShapingPotential(fspa, WEIGHTS)
    cells = aug.cell_obs.astype(np.float64)
    phi = np.stack(
        [potential(np.full(len(cells), q), cells) for q in range(aug.n_q)], axis=1
    )  # (n_s, n_q)
    assert np.ptp(phi[:, fspa.initial]) > 1.0  # the distance term varies over the grid
    exact = value_iteration(aug, GAMMA).q_table
    shaped = _shaped_value_iteration(aug, phi)
    assert np.max(np.abs(shaped - exact)) > 0.5  # shaping changed the learned values...
    np.testing.assert_allclose(shaped + phi[:, :, None], exact, atol=1e-8)  # ...by Phi alone
    np.testing.assert_array_equal(shaped.argmax(axis=2), exact.argmax(axis=2))
    model = build_grid_model()
    table = TabularCritic(shaped.astype(np.float32), model.width, model.height, "y_major")
    critic = ShapedCritic(table, fspa, WEIGHTS)
    for q in range(aug.n_q):
        qs = np.full(len(cells), q)
        np.testing.assert_allclose(critic.q_values(aug.cell_obs, qs), exact[:, q, :], atol=1e-5)


def test_env_adds_the_shaping_term_and_it_telescopes() -> None:
    """The wrapper's reward is the task reward plus ``g Phi(s', q') - Phi(s, q)`` (Phi = 0 at
    termination); summed with discounts over an episode that is ``g^T Phi_T - Phi_0``."""
    plain = make_fspa_env("grid", PHI_1)
    shaped = make_fspa_env("grid", PHI_1, shaping=WEIGHTS, discount=GAMMA)
    potential = ShapingPotential(shaped.automaton, WEIGHTS)
    rng = np.random.default_rng(3)
    for episode in range(5):
        plain.reset(seed=episode)
        o2, info = shaped.reset(seed=episode)
        phi0 = float(potential(np.array([info["fspa_state"]]), o2[None, :2].astype(float))[0])
        assert info["potential"] == pytest.approx(phi0)
        prev, total, discount = phi0, 0.0, 1.0
        for _ in range(300):
            action = int(rng.integers(5))
            o1, r1, t1, _, _ = plain.step(action)
            o2, r2, t2, tr2, info = shaped.step(action)
            assert t1 == t2
            np.testing.assert_array_equal(o1, o2)
            q = np.array([info["fspa_state"]])
            phi = 0.0 if t2 else float(potential(q, o2[None, :2].astype(float))[0])
            assert r2 == pytest.approx(r1 + GAMMA * phi - prev, abs=1e-9)
            total += discount * (r2 - r1)
            discount *= GAMMA
            prev = phi
            if t2 or tr2:
                break
        assert total == pytest.approx(discount * prev - phi0, abs=1e-9)


def test_shaping_needs_the_learners_discount() -> None:
    with pytest.raises(ConfigError, match="discount"):
        make_fspa_env("grid", PHI_1, shaping=WEIGHTS)


def test_configs_carry_shaping_and_dqn_refuses_it() -> None:
    config = SACConfig(shaping=True, shaping_distance_weight=2.0)
    assert config.potential() == Potential(1.0, 2.0, 1.0)
    assert config_from_dict(config.to_dict()) == config
    assert SACConfig().potential() is None
    with pytest.raises(ConfigError, match="continuous"):
        DQNConfig(shaping=True)
    with pytest.raises(ConfigError, match="clip"):
        SACConfig(shaping=True, shaping_clip=-1.0)


@pytest.mark.pybullet
def test_a_shaped_sac_skill_keeps_the_task_critic_and_replay(
    tmp_path: Path, tiny_sac: Callable[..., SACConfig]
) -> None:
    """A tiny budget: the critic answers ``Q_shaped + Phi``, the replay holds the task's 0/1
    rewards (the buffer held shaped ones), and both survive the bundle round trip."""
    spec = "F(psi_r & F(psi_g & F psi_b))"
    config = tiny_sac(
        horizon=40, eval_episodes=2, curriculum=True, shaping=True, random_automaton_reset=True
    )
    skill = train_skill("skillbank/PlatesEE-v0", spec, config)
    critic = skill.critic
    assert isinstance(critic, ShapedCritic) and isinstance(critic.inner, TwinQCritic)
    replay = skill.replay
    assert set(np.unique(np.round(replay.rewards, 5)).tolist()) <= {0.0, 1.0}
    expected = skill.fspa.reward(replay.fspa_q, replay.next_obs.astype(np.float64))
    np.testing.assert_allclose(replay.rewards, expected, atol=1e-5)
    obs, q, act = replay.obs[:20], replay.fspa_q[:20], replay.actions[:20]
    phi = ShapingPotential(skill.fspa, config.potential())(q, obs.astype(np.float64))
    assert np.any(phi != 0.0)
    np.testing.assert_allclose(
        critic.q_values(obs, q, act), critic.inner.q_values(obs, q, act) + phi, rtol=1e-6
    )
    save_bundle(to_bundle(skill, "traverse", "v1"), tmp_path / "traverse.zip")
    back = skill_from_bundle(load_bundle(tmp_path / "traverse.zip"))
    assert isinstance(back.critic, ShapedCritic) and back.config == config
    np.testing.assert_allclose(back.critic.q_values(obs, q, act), critic.q_values(obs, q, act))


def test_counterfactuals_are_what_the_automaton_says_from_every_other_state() -> None:
    env = make_fspa_env("grid", PHI_1, shaping=WEIGHTS, discount=GAMMA, terminal_bonus=0.5)
    fspa = env.automaton
    potential = ShapingPotential(fspa, WEIGHTS)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=0)
    seen_progress = 0
    for _ in range(400):
        nxt, _, terminated, truncated, info = env.step(int(rng.integers(5)))
        out = env.counterfactuals(obs, nxt)
        assert [q for q, *_ in out] == [
            q for q in fspa.non_terminal_states() if q != info["fspa_prev_state"]
        ]
        s, s2 = obs[None, :2].astype(float), nxt[None, :2].astype(float)
        for q, q2, reward, done in out:
            assert q2 == fspa.step(q, s2[0]) and done == fspa.is_terminal(q2)
            expected = float(fspa.reward(np.array([q]), s2)[0])
            expected += 0.5 if fspa.is_final(q2) else 0.0
            phi_next = 0.0 if done else float(potential(np.array([q2]), s2)[0])
            expected += GAMMA * phi_next - float(potential(np.array([q]), s)[0])
            assert reward == pytest.approx(expected, abs=1e-9)
            seen_progress += q2 != q
        obs = nxt
        if terminated or truncated:
            obs, _ = env.reset()
    assert seen_progress > 0


@pytest.mark.pybullet
def test_counterfactual_buffer_stores_copies_and_the_skill_keeps_the_observed(
    tiny_sac: Callable[..., SACConfig],
) -> None:
    from skillbank.skills.sb3 import train_sb3
    from skillbank.skills.skill import build_fspa

    world = "skillbank/PlatesEE-v0"
    _, _, fspa = build_fspa(world, "F(psi_r & F(psi_g & F psi_b))")
    config = tiny_sac(budget=200, horizon=30, counterfactual=True, random_automaton_reset=True)
    out = train_sb3(world, fspa, config)
    buf = out.model.replay_buffer
    copies = len(fspa.non_terminal_states()) - 1
    assert buf.pos == 200 * (1 + copies) and int(buf.observed[: buf.pos].sum()) == 200
    stored = buf.observations[: buf.pos, 0]
    q_stored = np.argmax(stored[:, 22:], axis=1)
    n = fspa.encoding_dim
    q_next = np.argmax(buf.next_observations[: buf.pos, 0, 22 : 22 + n], axis=1)
    expected = fspa.reward(q_stored, buf.next_observations[: buf.pos, 0, :22].astype(float))
    np.testing.assert_allclose(buf.rewards[: buf.pos, 0], expected, atol=1e-6)
    np.testing.assert_array_equal(
        q_next, fspa.step_batch(q_stored, buf.next_observations[: buf.pos, 0, :22].astype(float))
    )
    assert len(out.replay) == 200
    np.testing.assert_array_equal(out.replay.obs, stored[buf.observed[: buf.pos], :22])


@pytest.mark.pybullet
def test_hindsight_moves_a_plate_to_where_the_end_effector_went(
    tiny_sac: Callable[..., SACConfig],
) -> None:
    from skillbank.skills.sb3 import train_sb3
    from skillbank.skills.skill import build_fspa

    world = "skillbank/PlatesEE-v0"
    _, _, fspa = build_fspa(world, "F(psi_r & F(psi_g & F psi_b))")
    # horizon 25: 8 whole episodes (or more, where the automaton ends one early)
    config = tiny_sac(
        budget=200, horizon=25, hindsight=2, shaping=True, random_automaton_reset=True
    )
    out = train_sb3(world, fspa, config)
    buf = out.model.replay_buffer
    seen = buf.observed[: buf.pos]
    obs, nxt = buf.observations[: buf.pos, 0], buf.next_observations[: buf.pos, 0]
    n_q = len(fspa.non_terminal_states())
    relabelled = ~seen
    assert int(seen.sum()) == 200 and int(relabelled.sum()) % (2 * n_q) == 0
    assert int(relabelled.sum()) >= 2 * n_q * 8 * 20
    reached = nxt[seen, 19:22]
    plates_r, plates_n = obs[relabelled, 7:16], nxt[relabelled, 7:16]
    np.testing.assert_array_equal(plates_r, plates_n)  # plates do not move
    for row in plates_r[:: max(1, len(plates_r) // 50)]:
        moved = [row[3 * i : 3 * i + 3] for i in range(3)]
        assert any(np.min(np.abs(reached - p).max(axis=1)) == 0.0 for p in moved)
    q, q2 = np.argmax(obs[relabelled, 22:], axis=1), np.argmax(nxt[relabelled, 22:], axis=1)
    s, s2 = obs[relabelled, :22].astype(float), nxt[relabelled, :22].astype(float)
    np.testing.assert_array_equal(q2, fspa.step_batch(q, s2))
    potential = ShapingPotential(fspa, config.potential())
    ends = np.array([fspa.is_terminal(int(v)) for v in q2])
    expected = fspa.reward(q, s2) + config.discount * potential(q2, s2) * ~ends - potential(q, s)
    np.testing.assert_allclose(buf.rewards[: buf.pos, 0][relabelled], expected, atol=1e-4)
    assert np.mean(q2 != q) > np.mean(np.argmax(nxt[seen, 22:], 1) != np.argmax(obs[seen, 22:], 1))


def test_shaped_critic_is_differentiable_for_extraction() -> None:
    """Policy extraction ascends ``torch_q``: it must equal ``q_values`` and keep the inner
    critic's gradient in the actions (the potential does not depend on them)."""
    import torch

    from skillbank.skills.skill import build_fspa

    _, _, fspa = build_fspa("skillbank/PlatesEE-v0", "F(psi_r & F(psi_g & F psi_b))")
    torch.manual_seed(0)
    inner = TwinQCritic(22, fspa.encoding_dim, 3, [16, 16], -np.ones(3), np.ones(3))
    critic = ShapedCritic(inner, fspa, Potential(5.0, 5.0, 1.0))
    rng = np.random.default_rng(0)
    obs = rng.uniform(-0.5, 0.8, size=(8, 22)).astype(np.float32)
    qs = rng.integers(0, 3, size=8)
    acts = rng.uniform(-1, 1, size=(8, 3)).astype(np.float32)
    x = torch.from_numpy(np.concatenate([obs, fspa.encode(qs)], axis=1))
    a = torch.from_numpy(acts).requires_grad_(True)
    values = critic.torch_q(x, a)
    np.testing.assert_allclose(values.detach().numpy(), critic.q_values(obs, qs, acts), rtol=1e-5)
    values.sum().backward()
    a2 = torch.from_numpy(acts).requires_grad_(True)
    inner.torch_q(x, a2).sum().backward()
    assert a.grad is not None and a2.grad is not None
    np.testing.assert_allclose(a.grad.numpy(), a2.grad.numpy())
