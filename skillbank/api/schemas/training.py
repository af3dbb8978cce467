"""Models of the trainings the API queues: the request, a training with its runs, a page."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Self

from pydantic import ConfigDict, Field, model_validator

from skillbank.api.schemas.base import (
    ALIAS_PATTERN,
    ID_PATTERN,
    SKILL_NAME_PATTERN,
    WORLD_ID_PATTERN,
    JobStatus,
    Model,
    model_with,
)
from skillbank.api.schemas.work import JobRead
from skillbank.bounds import MAX_DB_INT
from skillbank.registry.meaning import MAX_SPEC_CHARS
from skillbank.registry.trainings import TrainingInfo, TrainingRunInfo


class TrainingCreate(Model):
    """Body of ``POST /trainings``: what to train, how, and what to call it."""

    model_config = ConfigDict(extra="forbid")

    world: str | None = Field(
        default=None,
        pattern=WORLD_ID_PATTERN,
        description="The world to train in (an id or a short name such as `grid`)",
        examples=["grid"],
    )
    spec: str | None = Field(
        default=None,
        min_length=1,
        max_length=MAX_SPEC_CHARS,
        description="The TLTL task to train a skill for",
        examples=["F b"],
    )
    name: str = Field(
        pattern=SKILL_NAME_PATTERN, description="The skill the new version is registered under"
    )
    version_label: str = Field(default="", max_length=128, description="The version's label")
    alias: str | None = Field(
        default=None, pattern=ALIAS_PATTERN, description="Point this alias at the new version"
    )
    algorithm: str | None = Field(
        default=None,
        max_length=32,
        description="tabular_q (the default), value_iteration, dqn, sac, td3 or ddpg",
        examples=["tabular_q"],
    )
    config: dict[str, Any] | None = Field(
        default=None,
        description="Training options of the algorithm (its config's fields)",
        examples=[{"n_envs": 256, "eval_episodes": 50}],
    )
    budget: int | None = Field(
        default=None,
        description="Environment steps, updates (tabular_q) or iterations (value_iteration): "
        "1 to the server's SKILLBANK_MAX_TRAINING_STEPS (422 naming it otherwise); default "
        "the config's",
        examples=[200_000],
    )
    seed: int | None = Field(
        default=None, ge=0, le=MAX_DB_INT, description="Seed of the run (default the config's, 0)"
    )
    seeds: list[Annotated[int, Field(ge=0, le=MAX_DB_INT)]] | None = Field(
        default=None,
        min_length=1,
        max_length=64,
        description="Seeds to train, one job each (instead of `seed`): the best by a "
        "validation (the same episodes for every seed) is registered, the others' figures kept "
        "in its lineage",
        examples=[[0, 1, 2, 3]],
    )
    from_composition: str | None = Field(
        default=None,
        pattern=ID_PATTERN,
        description="Fine-tune from this succeeded composition (its spec and world are the "
        "training's)",
    )
    validate_: bool | dict[str, Any] = Field(
        default=True,
        alias="validate",
        description="Validate the new version once registered: `true` (the default), `false`, "
        "or validation options (episodes, seed, threshold, sprt, ...)",
    )

    @model_validator(mode="after")
    def _task(self) -> TrainingCreate:
        if self.from_composition is None and (self.spec is None or self.world is None):
            raise ValueError("give world and spec (or from_composition)")
        return self


class CurvePointRead(Model):
    """The run at ``step``: its evaluated success and mean episode return, where known."""

    step: int
    success: float | None
    mean_return: float | None


class TrainingRunRead(Model):
    """One seed of a training: its job's status and progress, steps done, curve, result."""

    id: str
    seed: int
    status: JobStatus
    progress: float = Field(ge=0.0, le=1.0)
    message: str
    steps_done: int
    latest_success: float | None = Field(description="The latest evaluated success rate")
    curve: list[CurvePointRead]
    node_id: str | None = Field(
        description="The node that ran it (last): its Ray node id, or `local:<host>`"
    )
    attempts: int
    history: list[dict[str, Any]] = Field(
        default_factory=list,
        description="Its attempts: node, worker, when it started, the step it resumed from, "
        "how it ended",
    )
    result: dict[str, Any] | None = Field(
        description="What it reached: its training record, the validation queued"
    )
    job: JobRead
    created_at: datetime
    updated_at: datetime

    @classmethod
    def of(cls, value: object) -> Self:
        """From a :class:`~skillbank.registry.trainings.TrainingRunInfo`; progress is its
        job's."""
        assert isinstance(value, TrainingRunInfo)
        return model_with(cls, value, progress=value.job.progress, message=value.job.message)


class TrainingRead(Model):
    """A training: its request and config, status and progress, runs, the version it
    registered, its validation, and why it stopped otherwise."""

    id: str
    name: str
    version_label: str
    alias: str | None
    world_id: str
    spec: str
    algorithm: str
    config: dict[str, Any] = Field(description="The trainer config as it runs")
    budget: int
    seeds: list[int]
    from_composition_id: str | None
    request: dict[str, Any] = Field(description="The request as it was written")
    status: JobStatus
    progress: float = Field(ge=0.0, le=1.0)
    steps_done: int
    error: str | None = Field(description="Why the training failed or was cancelled")
    version_id: int | None
    skill: str | None = Field(description="The skill of the version registered")
    version: int | None = Field(description="The number of the version registered")
    validation_id: str | None = Field(description="The validation queued for the version")
    runs: list[TrainingRunRead]
    created_by: str | None
    created_at: datetime
    updated_at: datetime

    @classmethod
    def of(cls, value: object) -> Self:
        """From a :class:`~skillbank.registry.trainings.TrainingInfo`; progress is its runs'."""
        assert isinstance(value, TrainingInfo)
        runs = [TrainingRunRead.of(r) for r in value.runs]
        done = value.status == "succeeded"
        progress = 1.0 if done or not runs else sum(r.progress for r in runs) / len(runs)
        return model_with(cls, value, runs=runs, progress=progress, steps_done=value.steps_done)


class TrainingPage(Model):
    """Trainings, newest first, and their total count."""

    data: list[TrainingRead]
    count: int
