"""Indexes of the skill search's version tags and text.

* ``ix_skill_versions_id_skill_id``: a search by a version's tag (``tag=k=v`` held by a
  version) maps each tagged version to its skill; with this index the skill is read from the
  index entry instead of from the wide version row (its FSPA, config, training record).
* ``ix_skill_versions_skill_id_spec_text`` (SQLite only): ``q`` looks for text in every
  version's spec; the specs are then read from this narrow covering index rather than from
  every version row. PostgreSQL refuses a B-tree entry over about 2.7 kB, less than a spec
  may hold (4,000 characters), so it has no such index and reads the rows.

Revision ID: 0009
Revises: 0008
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _sqlite() -> bool:
    return op.get_bind().dialect.name == "sqlite"


def upgrade() -> None:
    """Create the indexes (the text index on SQLite only)."""
    op.create_index("ix_skill_versions_id_skill_id", "skill_versions", ["id", "skill_id"])
    if _sqlite():
        op.create_index(
            "ix_skill_versions_skill_id_spec_text", "skill_versions", ["skill_id", "spec_text"]
        )


def downgrade() -> None:
    """Drop them."""
    if _sqlite():
        op.drop_index("ix_skill_versions_skill_id_spec_text", table_name="skill_versions")
    op.drop_index("ix_skill_versions_id_skill_id", table_name="skill_versions")
