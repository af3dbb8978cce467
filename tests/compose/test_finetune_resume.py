"""A tabular fine-tuning stopped after a checkpoint and resumed from it ends where an
uninterrupted one ends (the same table, the same figures)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from skillbank.compose.finetune import finetune
from skillbank.compose.query import parse_query
from skillbank.compose.service import CompositionOptions, Operand
from skillbank.skills.checkpoint import TrainerState, decode_state, encode_state
from skillbank.skills.config import TabularQConfig
from skillbank.skills.record import TrainingProgress


class Interrupted(Exception):
    """The fine-tuning was stopped (as a lost worker stops it)."""


@dataclass
class Memory:
    every_steps: int
    start: bytes | None = None
    saved: list[bytes] = field(default_factory=list)

    def resume(self) -> TrainerState | None:
        return None if self.start is None else decode_state(self.start, "tabular_q")

    def save(self, state: TrainerState) -> None:
        self.saved.append(encode_state(state))


def test_a_resumed_tabular_fine_tuning_ends_where_an_uninterrupted_one_ends(
    grid_operands: dict[str, Operand],
) -> None:
    operands = [grid_operands["phi1"], grid_operands["phi2"]]
    query = parse_query("phi1@1 & phi2@1")
    config = TabularQConfig(n_updates=60_000, n_envs=16, seed=4, eval_episodes=20)
    whole = finetune(operands, query, CompositionOptions(), config)
    first = Memory(every_steps=10_000)

    def stop_after_a_save(report: TrainingProgress) -> None:
        if first.saved:
            raise Interrupted

    with pytest.raises(Interrupted):
        finetune(
            operands, query, CompositionOptions(), config, progress=stop_after_a_save, saver=first
        )
    assert 0 < decode_state(first.saved[0]).step < config.n_updates
    at = decode_state(first.saved[0]).step
    seen: list[int] = []
    second = Memory(10_000, start=first.saved[0])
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
