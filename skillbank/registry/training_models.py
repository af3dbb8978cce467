"""SQLAlchemy models of training jobs (revisions 0005 and 0008).

* :class:`TrainingRow`: a request to train a skill (from scratch, or warm-started from a
  composition), the version it registered, and why it stopped otherwise.
* :class:`TrainingRunRow`: one seed of a training, run by one job: its progress (steps done,
  the latest evaluated success, the curve so far), where it ran and each attempt
  (``history``).
* :class:`TrainingCheckpointRow`: a run's latest trainer state, or the skill it trained
  waiting for the choice of the best seed, as a blob (`db gc` keeps it while the row lives).

They share :data:`skillbank.registry.models.Base`; like the other rows they never leave
:mod:`skillbank.registry`.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Mapped, mapped_column

from skillbank.registry.models import Base, JSONType, utcnow

__all__ = [
    "CHECKPOINT_KINDS",
    "TRAINING_STATUSES",
    "TrainingCheckpointRow",
    "TrainingRow",
    "TrainingRunRow",
]

TRAINING_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
#: ``state``: the trainer's state to resume from; ``candidate``: the skill's bundle, trained.
CHECKPOINT_KINDS = ("state", "candidate")


class TrainingRow(Base):
    """A training request and its outcome (``version_id`` once registered)."""

    __tablename__ = "trainings"
    __table_args__ = (
        sa.CheckConstraint(
            "status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')",
            name="status_known",
        ),
        sa.CheckConstraint("budget >= 1", name="budget_positive"),
        sa.Index("ix_trainings_created_at", "created_at"),
    )
    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(64))
    version_label: Mapped[str] = mapped_column(sa.String(128), default="")
    alias: Mapped[str | None] = mapped_column(sa.String(64))
    world_id: Mapped[str] = mapped_column(sa.String(128))
    spec_text: Mapped[str] = mapped_column(sa.Text)
    algorithm: Mapped[str] = mapped_column(sa.String(64))
    # the trainer config as it will run (defaults filled in, the budget and seed included)
    config: Mapped[dict[str, Any]] = mapped_column(JSONType)
    budget: Mapped[int] = mapped_column(sa.Integer)
    seeds: Mapped[list[int]] = mapped_column(JSONType)
    from_composition_id: Mapped[str | None] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="RESTRICT"), index=True
    )
    # the request as it was written, for the version's lineage
    request: Mapped[dict[str, Any]] = mapped_column(JSONType)
    status: Mapped[str] = mapped_column(sa.String(16), default="queued")
    version_id: Mapped[int | None] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="SET NULL"), index=True
    )
    error: Mapped[str | None] = mapped_column(sa.Text)
    created_by: Mapped[str | None] = mapped_column(sa.String(128))
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class TrainingRunRow(Base):
    """Seed ``seed`` of training ``training_id``, run by job ``job_id``."""

    __tablename__ = "training_runs"
    __table_args__ = (
        sa.UniqueConstraint("training_id", "seed"),
        sa.CheckConstraint("steps_done >= 0", name="steps_done_nonnegative"),
    )
    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True)
    training_id: Mapped[str] = mapped_column(
        sa.ForeignKey("trainings.id", ondelete="CASCADE"), index=True
    )
    seed: Mapped[int] = mapped_column(sa.Integer)
    job_id: Mapped[str] = mapped_column(sa.ForeignKey("jobs.id", ondelete="CASCADE"), unique=True)
    steps_done: Mapped[int] = mapped_column(sa.Integer, default=0)
    latest_success: Mapped[float | None] = mapped_column(sa.Float)
    # [[step, evaluated success or None, mean episode return or None], ...]
    curve: Mapped[list[list[Any]]] = mapped_column(JSONType)
    node_id: Mapped[str | None] = mapped_column(sa.String(128))
    attempts: Mapped[int] = mapped_column(sa.Integer, default=0)
    # what the seed reached (its training record and validation) once it finished
    result: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    # one entry per attempt: {attempt, node_id, worker_id, started_at, resumed_from, ended}
    history: Mapped[list[dict[str, Any]] | None] = mapped_column(JSONType)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class TrainingCheckpointRow(Base):
    """A blob of run ``run_id``: its latest ``state`` (at ``step``) or its ``candidate``."""

    __tablename__ = "training_checkpoints"
    __table_args__ = (
        sa.UniqueConstraint("run_id", "kind"),
        sa.CheckConstraint("kind IN ('state', 'candidate')", name="kind_known"),
    )
    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True)
    run_id: Mapped[str] = mapped_column(sa.ForeignKey("training_runs.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(sa.String(16))
    step: Mapped[int] = mapped_column(sa.BigInteger)
    attempt: Mapped[int] = mapped_column(sa.Integer)
    blob_sha256: Mapped[str] = mapped_column(
        sa.ForeignKey("blobs.sha256", ondelete="RESTRICT"), index=True
    )
    size: Mapped[int] = mapped_column(sa.BigInteger)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
