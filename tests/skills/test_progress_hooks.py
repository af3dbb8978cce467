"""``train_skill``'s progress hook: called by every trainer, with the evaluated success last,
and whatever it raises stops the training (how a cancelled or late job stops)."""

from __future__ import annotations

import pytest
import torch

from skillbank.skills.config import DQNConfig, TabularQConfig, ValueIterationConfig
from skillbank.skills.record import TrainingProgress
from skillbank.skills.skill import train_skill

GRID = "skillbank/GridWorld-v0"


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


class Stop(Exception):
    """Raised by a hook that wants the training to stop."""


@pytest.mark.parametrize(
    "config",
    [
        TabularQConfig(n_updates=8_192, n_envs=256, eval_episodes=10),
        ValueIterationConfig(tol=1e-6, eval_episodes=10),
        DQNConfig(budget=300, learning_starts=100, eval_episodes=2),
    ],
    ids=lambda c: c.algorithm,
)
def test_every_trainer_reports_its_steps_and_last_its_evaluated_success(config: object) -> None:
    reports: list[TrainingProgress] = []
    skill = train_skill(GRID, "F b", config, progress=reports.append)  # type: ignore[arg-type]
    *during, last = reports
    assert last.success_rate == skill.record.eval_success_rate
    assert last.mean_return == skill.record.eval_mean_return
    assert last.step == skill.record.budget and last.total == skill.config.steps
    assert all(r.success_rate is None for r in during)
    assert [r.step for r in during] == sorted(r.step for r in during)
    if not isinstance(config, ValueIterationConfig):  # the iterations report only at the end
        assert during and 0 < during[0].step < skill.record.budget


@pytest.mark.parametrize(
    "config",
    [
        TabularQConfig(n_updates=1_000_000, n_envs=16, eval_episodes=10),
        DQNConfig(budget=100_000, learning_starts=100, eval_episodes=2),
    ],
    ids=lambda c: c.algorithm,
)
def test_what_the_hook_raises_stops_the_training_where_it_is(config: object) -> None:
    reports: list[TrainingProgress] = []

    def stop_at_the_second(report: TrainingProgress) -> None:
        reports.append(report)
        if len(reports) == 2:
            raise Stop(f"stopped at step {report.step}")

    with pytest.raises(Stop, match="stopped at step"):
        train_skill(GRID, "F b", config, progress=stop_at_the_second)  # type: ignore[arg-type]
    assert len(reports) == 2 and reports[1].step < reports[1].total


def test_the_sb3_hook_comes_at_least_every_hook_period(monkeypatch: pytest.MonkeyPatch) -> None:
    import skillbank.skills.sb3_progress as sb3_progress

    monkeypatch.setattr(sb3_progress, "HOOK_EVERY_S", 0.0)  # every step is due
    reports: list[TrainingProgress] = []
    config = DQNConfig(budget=250, learning_starts=100, eval_episodes=2)
    train_skill(GRID, "F b", config, progress=reports.append)
    steps = [r.step for r in reports[:-1]]
    assert len(steps) >= 250 and steps == list(range(1, len(steps) + 1))
