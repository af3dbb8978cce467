"""Training jobs and lineage: trainings and their runs, cancelled jobs, where versions and
compositions came from.

* ``jobs.status`` may be ``cancelled`` (its check constraint is replaced).
* ``trainings`` (a training request, its config, budget, seeds, warm start and outcome) and
  ``training_runs`` (one seed of a training, run by one job, with its progress).
* ``skill_versions.lineage`` (where a version came from) and ``finetuned_from`` (the
  composition it was fine-tuned from); existing versions get NULL: what produced them was
  not recorded.
* ``composition_operands.reference`` (the operand as written; NULL for existing rows) and
  ``compositions.recomposed_from``.

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")
_OLD_STATUSES = "status IN ('queued', 'running', 'succeeded', 'failed')"
_NEW_STATUSES = "status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')"


def _job_statuses(condition: str) -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_constraint(op.f("ck_jobs_status_known"), type_="check")
        batch_op.create_check_constraint(op.f("ck_jobs_status_known"), condition)


def upgrade() -> None:
    """Create the training tables and add the lineage columns."""
    _job_statuses(_NEW_STATUSES)
    op.create_table(
        "trainings",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("version_label", sa.String(length=128), nullable=False),
        sa.Column("alias", sa.String(length=64), nullable=True),
        sa.Column("world_id", sa.String(length=128), nullable=False),
        sa.Column("spec_text", sa.Text(), nullable=False),
        sa.Column("algorithm", sa.String(length=64), nullable=False),
        sa.Column("config", JSON_TYPE, nullable=False),
        sa.Column("budget", sa.Integer(), nullable=False),
        sa.Column("seeds", JSON_TYPE, nullable=False),
        sa.Column("from_composition_id", sa.String(length=36), nullable=True),
        sa.Column("request", JSON_TYPE, nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("version_id", sa.Integer(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("created_by", sa.String(length=128), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(_NEW_STATUSES, name=op.f("ck_trainings_status_known")),
        sa.CheckConstraint("budget >= 1", name=op.f("ck_trainings_budget_positive")),
        sa.ForeignKeyConstraint(
            ["from_composition_id"],
            ["compositions.id"],
            name=op.f("fk_trainings_from_composition_id_compositions"),
            ondelete="RESTRICT",
        ),
        sa.ForeignKeyConstraint(
            ["version_id"],
            ["skill_versions.id"],
            name=op.f("fk_trainings_version_id_skill_versions"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trainings")),
    )
    with op.batch_alter_table("trainings", schema=None) as batch_op:
        batch_op.create_index("ix_trainings_created_at", ["created_at"], unique=False)
        batch_op.create_index(
            batch_op.f("ix_trainings_from_composition_id"), ["from_composition_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_trainings_version_id"), ["version_id"], unique=False)
    op.create_table(
        "training_runs",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("training_id", sa.String(length=36), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("job_id", sa.String(length=36), nullable=False),
        sa.Column("steps_done", sa.Integer(), nullable=False),
        sa.Column("latest_success", sa.Float(), nullable=True),
        sa.Column("curve", JSON_TYPE, nullable=False),
        sa.Column("node_id", sa.String(length=128), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("result", JSON_TYPE, nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("steps_done >= 0", name=op.f("ck_training_runs_steps_done_nonnegative")),
        sa.ForeignKeyConstraint(
            ["job_id"], ["jobs.id"], name=op.f("fk_training_runs_job_id_jobs"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["training_id"],
            ["trainings.id"],
            name=op.f("fk_training_runs_training_id_trainings"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_training_runs")),
        sa.UniqueConstraint("job_id", name=op.f("uq_training_runs_job_id")),
        sa.UniqueConstraint("training_id", "seed", name=op.f("uq_training_runs_training_id_seed")),
    )
    with op.batch_alter_table("training_runs", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_training_runs_training_id"), ["training_id"], unique=False
        )
    with op.batch_alter_table("skill_versions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("lineage", JSON_TYPE, nullable=True))
        batch_op.add_column(sa.Column("finetuned_from", sa.String(length=36), nullable=True))
        batch_op.create_index(
            batch_op.f("ix_skill_versions_finetuned_from"), ["finetuned_from"], unique=False
        )
        batch_op.create_foreign_key(
            batch_op.f("fk_skill_versions_finetuned_from_compositions"),
            "compositions",
            ["finetuned_from"],
            ["id"],
            ondelete="RESTRICT",
        )
    with op.batch_alter_table("composition_operands", schema=None) as batch_op:
        batch_op.add_column(sa.Column("reference", sa.String(length=200), nullable=True))
    with op.batch_alter_table("compositions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("recomposed_from", sa.String(length=36), nullable=True))
        batch_op.create_index(
            batch_op.f("ix_compositions_recomposed_from"), ["recomposed_from"], unique=False
        )
        batch_op.create_foreign_key(
            batch_op.f("fk_compositions_recomposed_from_compositions"),
            "compositions",
            ["recomposed_from"],
            ["id"],
            ondelete="RESTRICT",
        )


def downgrade() -> None:
    """Drop what :func:`upgrade` added; cancelled jobs become failed ones."""
    with op.batch_alter_table("compositions", schema=None) as batch_op:
        batch_op.drop_constraint(
            batch_op.f("fk_compositions_recomposed_from_compositions"), type_="foreignkey"
        )
        batch_op.drop_index(batch_op.f("ix_compositions_recomposed_from"))
        batch_op.drop_column("recomposed_from")
    with op.batch_alter_table("composition_operands", schema=None) as batch_op:
        batch_op.drop_column("reference")
    with op.batch_alter_table("skill_versions", schema=None) as batch_op:
        batch_op.drop_constraint(
            batch_op.f("fk_skill_versions_finetuned_from_compositions"), type_="foreignkey"
        )
        batch_op.drop_index(batch_op.f("ix_skill_versions_finetuned_from"))
        batch_op.drop_column("finetuned_from")
        batch_op.drop_column("lineage")
    op.drop_table("training_runs")
    op.drop_table("trainings")
    jobs = sa.table("jobs", sa.column("status", sa.String()), sa.column("error", sa.Text()))
    op.execute(
        sa.update(jobs)
        .where(jobs.c.status == "cancelled")
        .values(
            status="failed", error="cancelled (the revision that knew cancelled jobs was undone)"
        )
    )
    _job_statuses(_OLD_STATUSES)
