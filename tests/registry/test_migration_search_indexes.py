"""Migration 0009: the search's version-tag index (and, on SQLite, its spec index) come and
go; skills, versions and their tags stay."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from backends import index_names

from skillbank.registry import Database, Registry, migrate, tags
from skillbank.registry.search import SkillFilter
from skillbank.skills.bundle import SkillBundle, save_bundle

ON_BOTH = ("skill_versions", "ix_skill_versions_id_skill_id")
SQLITE_ONLY = ("skill_versions", "ix_skill_versions_skill_id_spec_text")


def test_upgrade_and_downgrade_of_0009(
    database_url: str, bundle_factory: Callable[..., SkillBundle], tmp_path: Path
) -> None:
    db = Database(database_url)
    sqlite = db.engine.dialect.name == "sqlite"
    try:
        migrate.upgrade(db, "0008")
        assert {ON_BOTH, SQLITE_ONLY}.isdisjoint(index_names(db.engine))
        migrate.upgrade(db)
        assert ON_BOTH in index_names(db.engine)
        assert (SQLITE_ONLY in index_names(db.engine)) == sqlite
        registry = Registry(db, temp_dir=tmp_path / "scratch")
        save_bundle(bundle_factory(), tmp_path / "b.zip")
        registry.register_bundle(tmp_path / "b.zip")
        tags.set_version_tag(registry, "reach_b", 1, "stage", "prod")
        found = registry.list_skills(SkillFilter(tags=(("stage", "prod"),), q="F B"))
        assert [s.name for s in found.data] == ["reach_b"]

        migrate.downgrade(db, "0008")
        assert migrate.current_revision(db) == "0008"
        assert {ON_BOTH, SQLITE_ONLY}.isdisjoint(index_names(db.engine))
        # the search needs no index to answer, only to answer fast
        found = registry.list_skills(SkillFilter(tags=(("stage", "prod"),), q="F B"))
        assert [s.name for s in found.data] == ["reach_b"]
        assert registry.get_version("reach_b", 1).tags == {"stage": "prod"}

        migrate.upgrade(db)
        assert ON_BOTH in index_names(db.engine)
    finally:
        db.dispose()
