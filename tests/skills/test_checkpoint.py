"""Trainer checkpoints: a tabular run resumed from a checkpoint ends where an uninterrupted one
ends; a checkpoint is read without unpickling and refused when it is anything else."""

from __future__ import annotations

import io
import pickle

import numpy as np
import pytest
from memory_checkpoints import Interrupted, Memory

from skillbank.errors import ArtifactError
from skillbank.skills.checkpoint import TrainerState, decode_state, encode_state
from skillbank.skills.config import TabularQConfig
from skillbank.skills.skill import train_skill

GRID = "skillbank/GridWorld-v0"
CONFIG = TabularQConfig(n_updates=40_000, n_envs=64, eval_episodes=50, seed=3)


def test_a_resumed_tabular_run_ends_where_an_uninterrupted_one_ends() -> None:
    whole = train_skill(GRID, "F b & F r", CONFIG)
    first = Memory(every_steps=8_000, trainer="tabular_q")
    with pytest.raises(Interrupted):
        train_skill(GRID, "F b & F r", CONFIG, progress=first.stop_after(2), checkpoints=first)
    resumed_from = decode_state(first.saved[-1])
    assert 0 < resumed_from.step < CONFIG.n_updates
    second = Memory(every_steps=8_000, start=first.saved[-1], trainer="tabular_q")
    resumed = train_skill(GRID, "F b & F r", CONFIG, checkpoints=second)
    np.testing.assert_allclose(
        resumed.critic.state_dict()["table"], whole.critic.state_dict()["table"]
    )
    assert resumed.record.eval_success_rate == whole.record.eval_success_rate
    assert resumed.record.return_curve == whole.record.return_curve
    np.testing.assert_array_equal(resumed.replay.obs, whole.replay.obs)
    # the resumed attempt saved only past its starting point
    assert all(decode_state(b).step > resumed_from.step for b in second.saved)


def test_a_checkpoint_of_another_config_is_refused() -> None:
    first = Memory(every_steps=8_000)
    train_skill(GRID, "F b", CONFIG, checkpoints=first)
    other = TabularQConfig(n_updates=40_000, n_envs=64, eval_episodes=50, seed=4)
    with pytest.raises(ArtifactError, match="another training"):
        train_skill(
            GRID, "F b", other, checkpoints=Memory(8_000, start=first.saved[0], trainer="tabular_q")
        )


def test_a_state_round_trips_and_a_pickle_is_refused() -> None:
    state = TrainerState("t", 7, {"w": np.arange(3.0)}, {"rng": {"state": 2**100}})
    back = decode_state(encode_state(state), "t")
    assert (back.trainer, back.step, back.meta) == ("t", 7, {"rng": {"state": 2**100}})
    np.testing.assert_array_equal(back.arrays["w"], np.arange(3.0))
    with pytest.raises(ArtifactError, match="not of"):
        decode_state(encode_state(state), "other")
    buf = io.BytesIO()
    np.savez(buf, __meta__=np.array([{"schema": 1}], dtype=object))
    with pytest.raises(ArtifactError):
        decode_state(buf.getvalue())
    with pytest.raises(ArtifactError):
        decode_state(pickle.dumps(state))
    with pytest.raises(ArtifactError, match="cannot be saved"):
        encode_state(TrainerState("t", 1, {"o": np.array([object()])}))
