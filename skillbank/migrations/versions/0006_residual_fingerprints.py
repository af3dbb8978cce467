"""The residual index: every state of every version's FSPA with its residual fingerprint.

Creates ``version_residuals`` (version, state, the state's residual fingerprint
(:func:`skillbank.automata.residual.residual_fingerprint`) and acceptance; indexed by
fingerprint) and fills it from each existing version's stored FSPA document.

Revision ID: 0006
Revises: 0005
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

from skillbank.automata.language import language_of_document
from skillbank.automata.residual import state_residuals

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")
_BATCH = 500


def _fill_residuals() -> None:
    bind = op.get_bind()
    versions = sa.table(
        "skill_versions", sa.column("id", sa.Integer()), sa.column("fspa", JSON_TYPE)
    )
    residuals = sa.table(
        "version_residuals",
        sa.column("version_id", sa.Integer()),
        sa.column("state", sa.Integer()),
        sa.column("fingerprint", sa.String(64)),
        sa.column("accepting", sa.Boolean()),
    )
    last = 0
    while True:
        rows = bind.execute(
            sa.select(versions.c.id, versions.c.fspa)
            .where(versions.c.id > last)
            .order_by(versions.c.id)
            .limit(_BATCH)
        ).all()
        if not rows:
            break
        values = [
            {"version_id": row_id, "state": q, "fingerprint": fp, "accepting": accepting}
            for row_id, doc in rows
            for q, (fp, accepting) in enumerate(state_residuals(language_of_document(doc)))
        ]
        bind.execute(residuals.insert(), values)
        last = rows[-1][0]


def upgrade() -> None:
    """Create ``version_residuals`` with its index, and fill it."""
    op.create_table(
        "version_residuals",
        sa.Column("version_id", sa.Integer(), nullable=False),
        sa.Column("state", sa.Integer(), nullable=False),
        sa.Column("fingerprint", sa.String(length=64), nullable=False),
        sa.Column("accepting", sa.Boolean(), nullable=False),
        sa.ForeignKeyConstraint(
            ["version_id"],
            ["skill_versions.id"],
            name=op.f("fk_version_residuals_version_id_skill_versions"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("version_id", "state", name=op.f("pk_version_residuals")),
    )
    with op.batch_alter_table("version_residuals", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_version_residuals_fingerprint"), ["fingerprint"], unique=False
        )
    _fill_residuals()


def downgrade() -> None:
    """Drop ``version_residuals`` and its index."""
    with op.batch_alter_table("version_residuals", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_version_residuals_fingerprint"))
    op.drop_table("version_residuals")
