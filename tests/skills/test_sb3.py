"""SB3 training on the augmented MDP: DQN on the grid world, SAC on PlatesEE (pipeline only)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from skills_cases import PHI_1, PHI_2, grid_augmented, grid_fspa

from skillbank.sim import get_world
from skillbank.skills.config import DDPGConfig, DQNConfig, SACConfig, TD3Config
from skillbank.skills.critics import MLPQCritic, TwinQCritic
from skillbank.skills.exact import (
    greedy_policy_of,
    optimal_success_probability,
    success_probability,
)
from skillbank.skills.record import TrainingProgress
from skillbank.skills.sb3 import build_model, make_env, sb3_parts, train_sb3
from skillbank.skills.sb3_buffer import CounterfactualReplayBuffer
from skillbank.skills.skill import build_fspa

GRID = "skillbank/GridWorld-v0"


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.mark.slow
@pytest.mark.parametrize(("spec", "budget"), [(PHI_1, 15_000), (PHI_2, 10_000)])
def test_dqn_reaches_the_optimal_success_probability(spec: str, budget: int) -> None:
    reports: list[TrainingProgress] = []
    config = DQNConfig(budget=budget, eval_episodes=20, seed=0)
    out = train_sb3(GRID, grid_fspa(spec), config, progress=reports.append)
    aug = grid_augmented(spec)
    assert isinstance(out.critic, MLPQCritic)
    # The rebuilt critic's greedy policy, judged exactly on the model.
    policy = greedy_policy_of(out.critic, aug.cell_obs, aug.n_q)
    exact = success_probability(policy, aug, 200)
    assert exact >= 0.95 * optimal_success_probability(aug, 200)
    assert out.record.metrics["exact_success_probability"] == pytest.approx(exact)
    assert out.record.budget == budget
    assert reports and reports[-1].step == budget
    # The rebuilt critic acts like the SB3 model on the augmented observations.
    obs = np.concatenate([aug.cell_obs, np.eye(aug.n_q, dtype=np.float32)[aug.initial_q]], 1)
    sb3_actions, _ = out.model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(sb3_actions, policy[np.arange(aug.n_cells), aug.initial_q])


def test_dqn_replay_is_the_buffer_in_world_units() -> None:
    fspa = grid_fspa(PHI_2)
    out = train_sb3(GRID, fspa, DQNConfig(budget=1_500, learning_starts=500, eval_episodes=2))
    replay = out.replay
    assert len(replay) == 1_500
    assert replay.obs.shape == (1_500, 2) and replay.actions.dtype == np.int64
    # Automaton states decoded from the one-hots agree with the FSPA's own step.
    stepped = fspa.step_batch(replay.fspa_q, replay.next_obs.astype(np.float64))
    np.testing.assert_array_equal(stepped, replay.fspa_next_q)
    np.testing.assert_array_equal(replay.terminated, [fspa.is_terminal(q) for q in stepped])
    expected = fspa.reward(replay.fspa_q, replay.next_obs.astype(np.float64))
    np.testing.assert_allclose(replay.rewards, expected)


@pytest.mark.pybullet
@pytest.mark.parametrize("config_type", [SACConfig, TD3Config, DDPGConfig])
def test_actor_critic_on_plates_ee_runs_end_to_end(config_type: type) -> None:
    """A tiny budget: the pipeline (env, SB3, extraction, evaluation), not the success rate."""
    world = "skillbank/PlatesEE-v0"
    _, signature, fspa = build_fspa(world, "F(psi_r & F(psi_g & F psi_b))")
    config = config_type(
        budget=200,
        learning_starts=100,
        batch_size=32,
        net_arch=(32, 32),
        horizon=30,
        eval_episodes=2,
        curriculum=True,
        random_automaton_reset=True,
    )
    out = train_sb3(world, fspa, config)
    assert isinstance(out.critic, TwinQCritic) and out.actor is not None
    assert out.critic.n_critics == (1 if config_type is DDPGConfig else 2)
    assert out.actor.kind == ("gaussian" if config_type is SACConfig else "deterministic")
    assert out.record.eval_episodes == 2 and 0.0 <= out.record.eval_success_rate <= 1.0
    replay = out.replay
    assert replay.obs.shape == (200, signature.dim) and replay.actions.shape == (200, 3)
    assert np.all(np.abs(replay.actions) <= 1.0 + 1e-6)  # PlatesEE's bounds, world units
    values = out.critic.q_values(replay.obs[:10], replay.fspa_q[:10], replay.actions[:10])
    assert values.shape == (10,) and np.all(np.isfinite(values))
    obs = np.concatenate([replay.obs[:10], fspa.encode(replay.fspa_q[:10])], axis=1)
    sb3_actions, _ = out.model.predict(obs, deterministic=True)
    np.testing.assert_allclose(
        out.actor.act(replay.obs[:10], replay.fspa_q[:10]), sb3_actions, atol=1e-5
    )


def test_seeded_counterfactual_run_fills_the_buffer_as_before() -> None:
    """The training env, model and buffer give the numbers recorded when every training episode
    got its own reset seed (``sb3_env.EpisodeSeeds``; before that, since ``sb3.py`` was split
    into modules, one seeded stream ran through all episodes): all steps before
    ``learning_starts`` are seeded random actions, so the buffer depends on the env, the
    curriculum and the buffer class alone."""
    _, _, fspa = build_fspa(GRID, "F(r & F g)")
    config = DQNConfig(
        budget=400,
        learning_starts=1000,
        horizon=40,
        counterfactual=True,
        curriculum=True,
        random_automaton_reset=True,
        step_penalty=0.01,
        terminal_bonus=2.0,
        trap_penalty=1.0,
        seed=3,
        net_arch=(8,),
    )
    model = build_model(config, make_env(GRID, fspa, config))
    assert type(model.replay_buffer) is CounterfactualReplayBuffer
    model.learn(total_timesteps=400)
    buf, n = model.replay_buffer, 800
    assert buf.pos == n and int(buf.observed[:n].sum()) == 400
    assert float(buf.rewards[:n].astype(np.float64).sum()) == pytest.approx(-3.9999997839331627)
    assert float(buf.observations[:n].astype(np.float64).sum()) == 6666.0
    assert float(buf.next_observations[:n].astype(np.float64).sum()) == 6684.0
    assert int(buf.dones[:n].sum()) == 20 and int(buf.timeouts[:n].sum()) == 20
    _, actor, replay = sb3_parts(model, fspa, config)
    assert actor is None and len(replay) == 400 and int(replay.terminated.sum()) == 0
    assert float(replay.rewards.astype(np.float64).sum()) == pytest.approx(-2.999999901279807)
    assert int(replay.fspa_q.sum()) == 230 and int(replay.fspa_next_q.sum()) == 231
    assert int(replay.actions.sum()) == 794


def test_make_env_asks_the_world_for_its_episode_length_and_curriculum() -> None:
    """The world's declared facts, where the trainer matched substrings of world ids."""
    assert get_world(GRID).definition.episode_steps_kwarg == "horizon"
    assert get_world("grid").definition.training.curriculum_radii == (1.0, 15.0)
    for plates in ("skillbank/Plates-v0", "skillbank/PlatesEE-v0"):
        assert get_world(plates).definition.episode_steps_kwarg == "episode_steps"
        assert get_world(plates).definition.training.curriculum_radii == (0.1, 0.6)
    _, _, fspa = build_fspa(GRID, "F r")
    env = make_env(GRID, fspa, DQNConfig(horizon=9, curriculum=True), training=False)
    assert env.unwrapped.horizon == 9  # type: ignore[attr-defined]
