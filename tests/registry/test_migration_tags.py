"""Migration 0007: skill tags and the search's indexes come and go; versions' tags, skills
and versions stay."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import sqlalchemy as sa
from backends import index_names

from skillbank.registry import Database, Registry, migrate, tags
from skillbank.skills.bundle import save_bundle

INDEXES = {
    ("tags", "ix_tags_key_value"),
    ("skill_tags", "ix_skill_tags_key_value"),
    ("skill_versions", "ix_skill_versions_world_id_skill_id"),
    ("skill_versions", "ix_skill_versions_fingerprint_skill_id"),
    ("skill_versions", "ix_skill_versions_world_fingerprint_skill_id"),
    ("skill_versions", "ix_skill_versions_created_by_skill_id"),
    ("skills", "ix_skills_created_at"),
}


def test_upgrade_and_downgrade_of_0007(
    database_url: str, bundle_factory: Any, tmp_path: Path
) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db, "0006")
        assert "skill_tags" not in sa.inspect(db.engine).get_table_names()
        assert INDEXES.isdisjoint(index_names(db.engine))
        migrate.upgrade(db)
        assert index_names(db.engine) >= INDEXES
        registry = Registry(db, temp_dir=tmp_path / "scratch")
        save_bundle(bundle_factory(), tmp_path / "b.zip")
        registry.register_bundle(tmp_path / "b.zip")
        tags.set_skill_tag(registry, "reach_b", "team", "arm")
        tags.set_version_tag(registry, "reach_b", 1, "stage", "prod")

        migrate.downgrade(db, "0006")
        assert migrate.current_revision(db) == "0006"
        assert "skill_tags" not in sa.inspect(db.engine).get_table_names()
        assert INDEXES.isdisjoint(index_names(db.engine))
        with db.engine.connect() as conn:
            assert conn.execute(sa.text("SELECT key, value FROM tags")).all() == [("stage", "prod")]
            assert conn.execute(sa.text("SELECT name FROM skills")).scalars().all() == ["reach_b"]

        migrate.upgrade(db)
        assert registry.get_skill("reach_b").tags == {}  # a skill's tags do not survive it
        assert registry.get_version("reach_b", 1).tags == {"stage": "prod"}
    finally:
        db.dispose()
