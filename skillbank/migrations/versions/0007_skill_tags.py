"""Tags on skills, and the indexes of the skill search.

* ``skill_tags``: key/value tags on a skill (a version's tags stay in ``tags``).
* ``ix_skill_tags_key_value`` and ``ix_tags_key_value``: a search by ``tag=k=v`` reads the
  skills holding the tag from an index instead of probing every skill.
* ``ix_skill_versions_{world_id,fingerprint,world_fingerprint,created_by}_skill_id`` and
  ``ix_skills_created_at``: the other filters of ``GET /skills`` (world, language
  fingerprint, world fingerprint, creator, created before/after); each version index ends in
  ``skill_id``, so that the skills a filter names are read from the index alone, never from
  the wide version rows.

Revision ID: 0007
Revises: 0005
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_INDEXES = (
    ("ix_tags_key_value", "tags", ["key", "value"]),
    ("ix_skill_versions_world_id_skill_id", "skill_versions", ["world_id", "skill_id"]),
    ("ix_skill_versions_fingerprint_skill_id", "skill_versions", ["fingerprint", "skill_id"]),
    (
        "ix_skill_versions_world_fingerprint_skill_id",
        "skill_versions",
        ["world_fingerprint", "skill_id"],
    ),
    ("ix_skill_versions_created_by_skill_id", "skill_versions", ["created_by", "skill_id"]),
    ("ix_skills_created_at", "skills", ["created_at"]),
)


def upgrade() -> None:
    """Create ``skill_tags`` and the search's indexes."""
    op.create_table(
        "skill_tags",
        sa.Column("skill_id", sa.Integer(), nullable=False),
        sa.Column("key", sa.String(length=64), nullable=False),
        sa.Column("value", sa.String(length=256), nullable=False),
        sa.ForeignKeyConstraint(
            ["skill_id"],
            ["skills.id"],
            name=op.f("fk_skill_tags_skill_id_skills"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("skill_id", "key", name=op.f("pk_skill_tags")),
    )
    op.create_index("ix_skill_tags_key_value", "skill_tags", ["key", "value"])
    for name, table, columns in _INDEXES:
        op.create_index(name, table, columns)


def downgrade() -> None:
    """Drop the indexes and ``skill_tags`` (the skills' tags are lost)."""
    for name, table, _ in reversed(_INDEXES):
        op.drop_index(name, table_name=table)
    op.drop_index("ix_skill_tags_key_value", table_name="skill_tags")
    op.drop_table("skill_tags")
