"""The training job: a cancel racing the registration, a job cancelled by itself, a failure's
reason: nothing half-stored, the training says what happened (a worker killed mid-training:
tests/workers/test_training_resume.py)."""

from __future__ import annotations

from typing import Any

import pytest
import sqlalchemy as sa

from skillbank.registry.jobs import JobStore
from skillbank.registry.models import BlobRow, VersionRow
from skillbank.registry.trainings import TrainingInfo, TrainingStore
from skillbank.skills.config import TabularQConfig
from skillbank.workers import (
    LocalExecutor,
    training_job,
)

GRID = "skillbank/GridWorld-v0"


def queue(registry: Any, n_updates: int = 4096, n_envs: int = 256) -> TrainingInfo:
    config = TabularQConfig(n_updates=n_updates, n_envs=n_envs, eval_episodes=10)
    return TrainingStore(registry.db).create(
        name="reach_b",
        world_id=GRID,
        spec_text="F b",
        algorithm="tabular_q",
        config=config.to_dict(),
        budget=n_updates,
        seeds=[0],
        request={"world": "grid", "spec": "F b", "name": "reach_b"},
        alias="prod",
        validate={"episodes": 5},
    )


def rows(registry: Any, table: Any) -> int:
    with registry.db.session() as s:
        return int(s.execute(sa.select(sa.func.count()).select_from(table)).scalar_one())


def test_a_cancel_after_training_rolls_the_registration_back(
    registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    training = queue(registry)
    store = TrainingStore(registry.db)
    real = training_job.train_skill

    def train_then_cancel(*args: Any, **kwargs: Any) -> Any:
        skill = real(*args, **kwargs)
        store.cancel(training.id, "someone")  # between the last report and the registration
        return skill

    monkeypatch.setattr(training_job, "train_skill", train_then_cancel)
    job = LocalExecutor(registry).run_once()
    assert job is not None and job.status == "cancelled" and job.result is None
    after = store.get(training.id)
    assert (after.status, after.error, after.version_id) == (
        "cancelled",
        "cancelled by someone",
        None,
    )
    assert after.validation_id is None and after.runs[0].result is None
    # the version, its alias, its validation and its bundle's blobs: none of them stored
    assert rows(registry, VersionRow) == 0 and rows(registry, BlobRow) == 0
    assert JobStore(registry.db).list(kind="validation") == ()


def test_a_job_cancelled_by_itself_cancels_its_training(
    registry: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skillbank.skills.record import TrainingProgress

    training = queue(registry)
    jobs = JobStore(registry.db)

    def cancelled_midway(world: str, spec: str, config: Any, progress: Any, **_: Any) -> Any:
        progress(TrainingProgress(10, config.steps, 0.0))
        jobs.cancel(training.runs[0].job.id)
        progress(TrainingProgress(20, config.steps, 0.0))
        raise AssertionError("the report after the cancel did not stop the training")

    monkeypatch.setattr(training_job, "train_skill", cancelled_midway)
    job = LocalExecutor(registry).run_once()
    assert job is not None and job.status == "cancelled"
    after = TrainingStore(registry.db).get(training.id)
    assert after.status == "cancelled" and after.runs[0].steps_done == 10
    assert [p.step for p in after.runs[0].curve] == [10]  # the report after the cancel: unwritten
    assert rows(registry, VersionRow) == 0


def test_a_failed_training_says_why(registry: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from skillbank.errors import WorldError

    training = queue(registry)

    def refuse(*_args: Any, **_kwargs: Any) -> Any:
        raise WorldError("tabular_q needs a world with an exact model (the grid world)")

    monkeypatch.setattr(training_job, "train_skill", refuse)
    job = LocalExecutor(registry).run_once()
    assert job is not None and job.status == "failed"
    after = TrainingStore(registry.db).get(training.id)
    assert after.status == "failed"
    assert after.error == "WorldError: tabular_q needs a world with an exact model (the grid world)"
    assert rows(registry, VersionRow) == 0
