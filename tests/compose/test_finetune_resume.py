"""A fine-tuning stopped after a checkpoint and resumed from it ends where an uninterrupted one
ends: tabular Q-learning on the grid (the same table), SAC on the plates arm (the same
networks, the same best model kept, the same report)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from memory_checkpoints import Interrupted, Memory

from skillbank.compose.finetune import WarmStart, finetune
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand
from skillbank.skills.bundle import load_bundle
from skillbank.skills.checkpoint import decode_state
from skillbank.skills.config import SACConfig, TabularQConfig


def test_a_resumed_tabular_fine_tuning_ends_where_an_uninterrupted_one_ends(
    grid_operands: dict[str, Operand],
) -> None:
    operands = [grid_operands["phi1"], grid_operands["phi2"]]
    query = parse_query("phi1@1 & phi2@1")
    config = TabularQConfig(n_updates=60_000, n_envs=16, seed=4, eval_episodes=20)
    whole = finetune(operands, query, CompositionOptions(), config)
    first = Memory(every_steps=10_000, trainer="tabular_q")
    with pytest.raises(Interrupted):
        finetune(
            operands, query, CompositionOptions(), config, progress=first.stop_after(), saver=first
        )
    assert 0 < decode_state(first.saved[0]).step < config.n_updates
    at = decode_state(first.saved[0]).step
    seen: list[int] = []
    second = Memory(10_000, start=first.saved[0], trainer="tabular_q")
    resumed = finetune(
        operands,
        query,
        CompositionOptions(),
        config,
        progress=lambda report: seen.append(report.step),
        saver=second,
    )
    # it went on from the checkpoint, not from the start
    assert seen and min(seen) >= at
    assert second.saved and all(decode_state(d).step > at for d in second.saved)
    table = resumed.skill.critic.state_dict()["table"]
    np.testing.assert_allclose(table, whole.skill.critic.state_dict()["table"])
    assert resumed.skill.record.return_curve == whole.skill.record.return_curve
    assert resumed.skill.record.eval_success_rate == whole.skill.record.eval_success_rate


ZOO = Path(__file__).resolve().parents[2] / "skillbank" / "zoo" / "skills"


def _arrays(skill: Any) -> dict[str, np.ndarray]:
    out = {f"critic.{k}": np.asarray(v) for k, v in skill.critic.state_dict().items()}
    out.update({f"actor.{k}": np.asarray(v) for k, v in skill.actor.state_dict().items()})
    return out


@pytest.mark.pybullet
def test_a_resumed_sac_fine_tuning_ends_where_an_uninterrupted_one_ends() -> None:
    torch.set_num_threads(1)
    operands = [
        Operand(name, 1, load_bundle(ZOO / f"{name}.zip", replay_data=True))
        for name in ("reach_red", "reach_green")
    ]
    query = parse_query("reach_red@1 & reach_green@1")
    config = SACConfig.from_dict(
        {
            **operands[0].bundle.manifest.config,
            "budget": 420,
            "eval_episodes": 1,
            "batch_size": 16,
            "horizon": 40,
        }
    )
    warm = WarmStart(behaviour_steps=20, pairs=128, updates=10, critic_updates=5, replay=False)

    def run(**kw: Any) -> Any:
        return finetune(
            operands, query, CompositionOptions(), config, warm=warm, select_every=100, **kw
        )

    whole = run()
    first = Memory(every_steps=150)
    with pytest.raises(Interrupted):
        run(progress=first.stop_after(), saver=first)
    at = decode_state(first.saved[0]).step
    # a checkpoint of the SAC steps, past the behaviour steps and an evaluation
    assert warm.behaviour_steps + 150 <= at < config.budget
    torch.manual_seed(7)
    np.random.seed(7)
    seen: list[int] = []
    second = Memory(150, start=first.saved[0])
    resumed = run(progress=lambda report: seen.append(report.step), saver=second)
    assert seen and min(seen) >= at - warm.behaviour_steps  # went on, not from the start
    mine, theirs = _arrays(resumed.skill), _arrays(whole.skill)
    assert mine.keys() == theirs.keys()
    for name, value in theirs.items():
        np.testing.assert_allclose(mine[name], value, rtol=0, atol=1e-6, err_msg=name)
    drop = ("warm_start_s",)
    assert {k: v for k, v in resumed.report.items() if k not in drop} == {
        k: v for k, v in whole.report.items() if k not in drop
    }
    assert resumed.skill.record.return_curve == whole.skill.record.return_curve
    assert resumed.skill.record.eval_success_rate == whole.skill.record.eval_success_rate
