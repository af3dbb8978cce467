"""Composition work: policy artifacts, composition jobs, validations.

Revision ID: 0002
Revises: 0001
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")


def upgrade() -> None:
    """Create composition_artifacts, composition_jobs and validations."""
    op.create_table(
        "composition_artifacts",
        sa.Column("composition_id", sa.String(length=36), nullable=False),
        sa.Column("role", sa.String(length=32), nullable=False),
        sa.Column("filename", sa.String(length=64), nullable=False),
        sa.Column("blob_sha256", sa.String(length=64), nullable=False),
        sa.Column("size", sa.BigInteger(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["blob_sha256"],
            ["blobs.sha256"],
            name=op.f("fk_composition_artifacts_blob_sha256_blobs"),
            ondelete="RESTRICT",
        ),
        sa.ForeignKeyConstraint(
            ["composition_id"],
            ["compositions.id"],
            name=op.f("fk_composition_artifacts_composition_id_compositions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("composition_id", "role", name=op.f("pk_composition_artifacts")),
    )
    with op.batch_alter_table("composition_artifacts", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_composition_artifacts_blob_sha256"), ["blob_sha256"], unique=False
        )

    op.create_table(
        "composition_jobs",
        sa.Column("job_id", sa.String(length=36), nullable=False),
        sa.Column("composition_id", sa.String(length=36), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["composition_id"],
            ["compositions.id"],
            name=op.f("fk_composition_jobs_composition_id_compositions"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["job_id"],
            ["jobs.id"],
            name=op.f("fk_composition_jobs_job_id_jobs"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("job_id", name=op.f("pk_composition_jobs")),
    )
    with op.batch_alter_table("composition_jobs", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_composition_jobs_composition_id"), ["composition_id"], unique=False
        )

    op.create_table(
        "validations",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("job_id", sa.String(length=36), nullable=False),
        sa.Column("composition_id", sa.String(length=36), nullable=True),
        sa.Column("version_id", sa.Integer(), nullable=True),
        sa.Column("options", JSON_TYPE, nullable=False),
        sa.Column("report", JSON_TYPE, nullable=True),
        sa.Column("passed", sa.Boolean(), nullable=True),
        sa.Column("created_by", sa.String(length=128), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "(composition_id IS NULL) <> (version_id IS NULL)",
            name=op.f("ck_validations_one_target"),
        ),
        sa.ForeignKeyConstraint(
            ["composition_id"],
            ["compositions.id"],
            name=op.f("fk_validations_composition_id_compositions"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["job_id"], ["jobs.id"], name=op.f("fk_validations_job_id_jobs"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["version_id"],
            ["skill_versions.id"],
            name=op.f("fk_validations_version_id_skill_versions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_validations")),
        sa.UniqueConstraint("job_id", name=op.f("uq_validations_job_id")),
    )
    with op.batch_alter_table("validations", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_validations_composition_id"), ["composition_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_validations_version_id"), ["version_id"], unique=False)


def downgrade() -> None:
    """Drop the three tables."""
    with op.batch_alter_table("validations", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_validations_version_id"))
        batch_op.drop_index(batch_op.f("ix_validations_composition_id"))
    op.drop_table("validations")
    with op.batch_alter_table("composition_jobs", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_composition_jobs_composition_id"))
    op.drop_table("composition_jobs")
    with op.batch_alter_table("composition_artifacts", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_composition_artifacts_blob_sha256"))
    op.drop_table("composition_artifacts")
