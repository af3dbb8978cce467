"""Migrations: empty -> head -> base on each database, and head matches the models."""

from __future__ import annotations

import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from skillbank.registry import Database, migrate
from skillbank.registry.models import compared_on, load_models


def _tables(db: Database) -> set[str]:
    return set(sa.inspect(db.engine).get_table_names())


def test_upgrade_then_downgrade(database_url: str) -> None:
    db = Database(database_url)
    try:
        assert migrate.current_revision(db) is None
        assert not migrate.is_at_head(db)
        migrate.upgrade(db)
        assert migrate.is_at_head(db)
        assert set(load_models().tables) <= _tables(db)
        migrate.upgrade(db)  # idempotent at head
        migrate.downgrade(db, "base")
        assert migrate.current_revision(db) is None
        assert _tables(db) - {"alembic_version"} == set()
        migrate.upgrade(db)
        assert migrate.is_at_head(db)
    finally:
        db.dispose()


def test_head_schema_matches_the_models(database_url: str) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db)
        with db.engine.connect() as conn:
            # as autogenerate compares (migrations/env.py): an index made on one dialect only
            # (models.only_on) is expected on that one alone
            opts = {"compare_type": True, "include_object": compared_on(conn.dialect.name)}
            diff = compare_metadata(MigrationContext.configure(conn, opts=opts), load_models())
        assert diff == []
    finally:
        db.dispose()


def test_constraints_are_named(database_url: str) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db)
        inspector = sa.inspect(db.engine)
        fks = inspector.get_foreign_keys("skill_versions")
        assert {fk["name"] for fk in fks} == {
            "fk_skill_versions_skill_id_skills",
            "fk_skill_versions_world_id_worlds",
            "fk_skill_versions_finetuned_from_compositions",
        }
        uniques = {u["name"] for u in inspector.get_unique_constraints("skill_versions")}
        assert "uq_skill_versions_skill_id_version" in uniques
    finally:
        db.dispose()
