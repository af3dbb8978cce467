"""Training checkpoints and the attempts of a training run.

* ``training_checkpoints``: the latest saved trainer state of a run (``kind = 'state'``) and
  the skill a run trained, waiting for the best seed to be chosen (``kind = 'candidate'``),
  each a blob (``blob_sha256``: `db gc` keeps a blob a row refers to). The rows of a finished
  training are released (deleted) and their blobs collected afterwards.
* ``training_runs.history``: one entry per attempt of the run (where it ran, from which step
  it resumed, how it ended); NULL for existing rows.

Revision ID: 0008
Revises: 0005
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")


def upgrade() -> None:
    """Create ``training_checkpoints`` and add ``training_runs.history``."""
    op.create_table(
        "training_checkpoints",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("run_id", sa.String(length=36), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("step", sa.BigInteger(), nullable=False),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("blob_sha256", sa.String(length=64), nullable=False),
        sa.Column("size", sa.BigInteger(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "kind IN ('state', 'candidate')", name=op.f("ck_training_checkpoints_kind_known")
        ),
        sa.ForeignKeyConstraint(
            ["run_id"],
            ["training_runs.id"],
            name=op.f("fk_training_checkpoints_run_id_training_runs"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["blob_sha256"],
            ["blobs.sha256"],
            name=op.f("fk_training_checkpoints_blob_sha256_blobs"),
            ondelete="RESTRICT",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_training_checkpoints")),
        sa.UniqueConstraint("run_id", "kind", name=op.f("uq_training_checkpoints_run_id_kind")),
    )
    with op.batch_alter_table("training_checkpoints", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_training_checkpoints_blob_sha256"), ["blob_sha256"], unique=False
        )
    with op.batch_alter_table("training_runs", schema=None) as batch_op:
        batch_op.add_column(sa.Column("history", JSON_TYPE, nullable=True))


def downgrade() -> None:
    """Drop what :func:`upgrade` added (the checkpoints' blobs become unreferenced)."""
    with op.batch_alter_table("training_runs", schema=None) as batch_op:
        batch_op.drop_column("history")
    op.drop_table("training_checkpoints")
