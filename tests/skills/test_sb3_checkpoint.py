"""Checkpoints of Stable-Baselines3 trainings: a run stopped after a checkpoint and resumed from
it in a fresh process state ends where an uninterrupted run of the same config ends (the same
weights, replay buffer, return curve and evaluation), for SAC, TD3 and DDPG on the plates arm
and DQN on the grid world; a checkpoint of another training is refused."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import torch
from memory_checkpoints import Interrupted, Memory

from skillbank.errors import ArtifactError
from skillbank.skills.checkpoint import TrainerState, decode_state, encode_state
from skillbank.skills.config import DDPGConfig, DQNConfig, SACConfig, TD3Config
from skillbank.skills.sb3 import train_sb3
from skillbank.skills.skill import build_fspa, train_skill

GRID = "skillbank/GridWorld-v0"
EE = "skillbank/PlatesEE-v0"
SMALL: dict[str, Any] = {
    "budget": 360,
    "learning_starts": 60,
    "batch_size": 16,
    "net_arch": (16, 16),
    "horizon": 30,
    "eval_episodes": 3,
    "buffer_size": 5_000,
    "seed": 5,
}


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _weights(model: Any) -> dict[str, np.ndarray]:
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def _interrupted_then_resumed(world: str, spec: str, config: Any, every: int) -> tuple[Any, int]:
    """A run stopped just after its first checkpoint, then one resumed from it."""
    _, _, fspa = build_fspa(world, spec)
    first = Memory(every_steps=every)
    with pytest.raises(Interrupted):
        train_sb3(world, fspa, config, progress=first.stop_after(), checkpoints=first)
    state = decode_state(first.saved[0])
    # whatever the interrupted run left in the global generators must not matter
    torch.manual_seed(12345)
    np.random.seed(12345)
    seen: list[int] = []
    second = Memory(every, start=first.saved[0])
    resumed = train_sb3(
        world, fspa, config, progress=lambda r: seen.append(r.step), checkpoints=second
    )
    # it went on from the checkpoint, not from the start
    assert seen and min(seen) > state.step
    assert second.saved and all(decode_state(d).step > state.step for d in second.saved)
    return resumed, state.step


CASES = [
    pytest.param(
        EE,
        "F(psi_r & F psi_g)",
        SACConfig(**SMALL, counterfactual=True, hindsight=1, random_automaton_reset=True),
        marks=pytest.mark.pybullet,
        id="sac-counterfactual-hindsight",
    ),
    pytest.param(
        EE,
        "F psi_g",
        TD3Config(**SMALL, curriculum=True),
        marks=pytest.mark.pybullet,
        id="td3-curriculum",
    ),
    pytest.param(EE, "F psi_b", DDPGConfig(**SMALL), marks=pytest.mark.pybullet, id="ddpg"),
    pytest.param(
        GRID,
        "F(r & F g)",
        DQNConfig(**{**SMALL, "budget": 900, "horizon": 40}, target_update_interval=50),
        id="dqn",
    ),
]


@pytest.mark.parametrize(("world", "spec", "config"), CASES)
def test_a_resumed_run_ends_where_an_uninterrupted_one_ends(
    world: str, spec: str, config: Any
) -> None:
    _, _, fspa = build_fspa(world, spec)
    whole = train_sb3(world, fspa, config)
    resumed, step = _interrupted_then_resumed(world, spec, config, every=150)
    assert config.learning_starts < step < config.budget  # resumed mid-learning
    assert resumed.model.num_timesteps == whole.model.num_timesteps == config.budget
    mine, theirs = _weights(resumed.model), _weights(whole.model)
    assert mine.keys() == theirs.keys()
    for name in theirs:
        np.testing.assert_allclose(mine[name], theirs[name], rtol=0, atol=1e-6, err_msg=name)
    for name in ("obs", "actions", "rewards", "next_obs", "fspa_q", "fspa_next_q"):
        np.testing.assert_array_equal(getattr(resumed.replay, name), getattr(whole.replay, name))
    assert resumed.record.return_curve == whole.record.return_curve
    assert resumed.record.eval_success_rate == whole.record.eval_success_rate
    assert resumed.record.eval_mean_return == whole.record.eval_mean_return


@pytest.mark.pybullet
def test_the_check_can_fail_a_resume_from_another_point_differs() -> None:
    """The comparison above tells runs apart: a run resumed from a checkpoint whose replay
    buffer was tampered with does not end where the uninterrupted one ends."""
    config = SACConfig(**SMALL)
    _, _, fspa = build_fspa(EE, "F psi_g")
    whole = train_sb3(EE, fspa, config)
    first = Memory(every_steps=150)
    with pytest.raises(Interrupted):
        train_sb3(EE, fspa, config, progress=first.stop_after(), checkpoints=first)
    state = decode_state(first.saved[0])
    arrays = dict(state.arrays)
    arrays["buffer.rewards"] = arrays["buffer.rewards"] + 1.0
    tampered = encode_state(TrainerState(state.trainer, state.step, arrays, state.meta))
    resumed = train_sb3(EE, fspa, config, checkpoints=Memory(150, start=tampered))
    mine, theirs = _weights(resumed.model), _weights(whole.model)
    assert any(not np.allclose(mine[k], theirs[k], rtol=0, atol=1e-6) for k in theirs)


@pytest.mark.pybullet
def test_checkpoints_come_at_episode_boundaries_every_n_steps() -> None:
    config = SACConfig(**SMALL)
    _, _, fspa = build_fspa(EE, "F psi_g")
    memory = Memory(every_steps=100)
    train_sb3(EE, fspa, config, checkpoints=memory)
    steps = [decode_state(data).step for data in memory.saved]
    # episodes of 30 steps (F psi_g rarely ends one sooner): the first boundary past each 100
    assert steps and steps == sorted(steps) and steps[-1] < config.budget
    assert all(b // 100 > a // 100 for a, b in zip([0, *steps], steps, strict=False))
    state = decode_state(memory.saved[0])
    assert state.trainer == "sb3-sac" and state.meta["config"] == config.to_dict()
    assert {"rng.torch", "rng.numpy", "last_obs", "curve.steps"} <= set(state.arrays)
    assert any(k.startswith("optim.critic.optimizer.") for k in state.arrays)
    assert "variable.log_ent_coef" in state.arrays


@pytest.mark.pybullet
def test_a_checkpoint_of_another_training_is_refused() -> None:
    config = SACConfig(**SMALL)
    _, _, fspa = build_fspa(EE, "F psi_g")
    memory = Memory(every_steps=100)
    with pytest.raises(Interrupted):
        train_sb3(EE, fspa, config, progress=memory.stop_after(), checkpoints=memory)
    other = SACConfig(**{**SMALL, "seed": 6})
    with pytest.raises(ArtifactError, match="another training"):
        train_sb3(EE, fspa, other, checkpoints=Memory(100, start=memory.saved[0]))
    td3 = TD3Config(**SMALL)
    with pytest.raises(ArtifactError, match="another training"):
        train_sb3(EE, fspa, td3, checkpoints=Memory(100, start=memory.saved[0]))


def test_train_skill_hands_its_checkpointer_to_the_sb3_trainer() -> None:
    memory = Memory(every_steps=200)
    config = DQNConfig(**{**SMALL, "budget": 700, "horizon": 40})
    skill = train_skill(GRID, "F r", config, checkpoints=memory)
    assert memory.saved and skill.record.budget == 700


def test_a_resume_with_another_torch_thread_count_says_so(caplog: pytest.LogCaptureFixture) -> None:
    config = DQNConfig(**{**SMALL, "budget": 700, "horizon": 40})
    _, _, fspa = build_fspa(GRID, "F r")
    memory = Memory(every_steps=200)
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with pytest.raises(Interrupted):
            train_sb3(GRID, fspa, config, progress=memory.stop_after(), checkpoints=memory)
        assert decode_state(memory.saved[0]).meta["threads"] == 1
        with caplog.at_level("WARNING", logger="skillbank.skills.sb3_checkpoint"):
            train_sb3(GRID, fspa, config, checkpoints=Memory(200, start=memory.saved[0]))
        assert not [r for r in caplog.records if "torch threads" in r.getMessage()]
        torch.set_num_threads(2)
        with caplog.at_level("WARNING", logger="skillbank.skills.sb3_checkpoint"):
            train_sb3(GRID, fspa, config, checkpoints=Memory(200, start=memory.saved[0]))
    finally:
        torch.set_num_threads(before)
    said = [r.getMessage() for r in caplog.records if "torch threads" in r.getMessage()]
    assert said == [
        "the checkpoint was saved with 1 torch threads and this run has 2: the resumed run's "
        "sums may round otherwise, and it may not end exactly where an uninterrupted one does"
    ]
