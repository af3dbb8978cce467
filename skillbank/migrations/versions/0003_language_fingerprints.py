"""Language fingerprints of skill versions; the spec a composition was asked for.

Adds ``skill_versions.fingerprint`` (the sha256 of the canonical minimal automaton of the
version's spec, :func:`skillbank.automata.language.fingerprint_of_document`), filled from each
existing row's stored FSPA document, indexed with ``world_id`` for ``GET /skills?equivalent_to=``;
and ``compositions.by_spec`` (the spec, world, chosen query and equivalence proof of a
composition asked for by specification).

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

from skillbank.automata.language import fingerprint_of_document

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

JSON_TYPE = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")
_BATCH = 500


def _fill_fingerprints() -> None:
    bind = op.get_bind()
    versions = sa.table(
        "skill_versions",
        sa.column("id", sa.Integer()),
        sa.column("fspa", JSON_TYPE),
        sa.column("fingerprint", sa.String(64)),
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
        for row_id, doc in rows:
            bind.execute(
                sa.update(versions)
                .where(versions.c.id == row_id)
                .values(fingerprint=fingerprint_of_document(doc))
            )
        last = rows[-1][0]


def upgrade() -> None:
    """Add and fill the fingerprint column and its index; add compositions.by_spec."""
    with op.batch_alter_table("skill_versions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("fingerprint", sa.String(length=64), nullable=True))
    _fill_fingerprints()
    with op.batch_alter_table("skill_versions", schema=None) as batch_op:
        batch_op.alter_column("fingerprint", existing_type=sa.String(length=64), nullable=False)
        batch_op.create_index(
            batch_op.f("ix_skill_versions_world_id_fingerprint"),
            ["world_id", "fingerprint"],
            unique=False,
        )
    with op.batch_alter_table("compositions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("by_spec", JSON_TYPE, nullable=True))


def downgrade() -> None:
    """Drop compositions.by_spec and the fingerprint column with its index."""
    with op.batch_alter_table("compositions", schema=None) as batch_op:
        batch_op.drop_column("by_spec")
    with op.batch_alter_table("skill_versions", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_skill_versions_world_id_fingerprint"))
        batch_op.drop_column("fingerprint")
