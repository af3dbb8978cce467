"""Migration 0004 fills the worlds' identity and every version's world record with the
built-in worlds' values; registration keeps a world's row at the server's definition."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from skillbank.registry import Database, Registry, migrate
from skillbank.registry.models import WorldRow
from skillbank.skills.bundle import save_bundle
from skillbank.worlds import get_world

GRID, PLATES, OTHER = "skillbank/GridWorld-v0", "skillbank/Plates-v0", "lab/Other-v0"


def _columns(db: Database, table: str) -> set[str]:
    return {c["name"] for c in sa.inspect(db.engine).get_columns(table)}


def _fill_0003(db: Database, bundle_factory: Any) -> None:
    """Worlds and versions as a registry at 0003 holds them (one world it does not ship)."""
    now = datetime.now(UTC)
    meta = sa.MetaData()
    meta.reflect(db.engine)
    m = bundle_factory().manifest
    with db.engine.begin() as conn:
        for wid in (GRID, PLATES, OTHER):
            conn.execute(
                meta.tables["worlds"].insert(),
                {"id": wid, "signature": m.signature, "created_at": now},
            )
        for i, wid in enumerate((GRID, GRID, OTHER), start=1):
            conn.execute(
                meta.tables["skills"].insert(),
                {"id": i, "name": f"s{i}", "next_version": 2, "created_at": now},
            )
            conn.execute(
                meta.tables["skill_versions"].insert(),
                {
                    "id": i, "skill_id": i, "version": 1, "version_label": "",
                    "spec_text": m.spec, "canonical_spec": m.spec, "fspa": m.fspa,
                    "world_id": wid, "observation_space": {}, "action_space": {},
                    "algorithm": "tabular_q", "config": {}, "discount": 0.95,
                    "reward_mode": "indicator", "critic_kind": "tabular", "critic_arch": {},
                    "actor_kind": None, "actor_arch": None, "training_record": {},
                    "bundle_sha256": "0" * 64, "bundle_size": 1, "created_at": now,
                    "created_by": None, "archived": False, "fingerprint": "f" * 64,
                },
            )  # fmt: skip


def test_upgrade_fills_worlds_and_versions_with_the_built_ins(
    database_url: str, bundle_factory: Any
) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db, "0003")
        _fill_0003(db, bundle_factory)
        migrate.upgrade(db)
        assert migrate.is_at_head(db)
        with db.engine.connect() as conn:
            worlds = {
                r.id: r
                for r in conn.execute(
                    sa.text(
                        "SELECT id, definition, world_fingerprint, package_versions FROM worlds"
                    )
                )
            }
            versions = {
                r.id: r
                for r in conn.execute(
                    sa.text(
                        "SELECT id, world_fingerprint, world_package_versions, world_warnings "
                        "FROM skill_versions"
                    )
                )
            }
        for wid in (GRID, PLATES):
            world = get_world(wid)
            row = worlds[wid]
            assert _json(row.definition) == world.definition.to_json()
            assert row.world_fingerprint == world.fingerprint
            assert _json(row.package_versions) == world.package_versions
        assert (worlds[OTHER].world_fingerprint, _json(worlds[OTHER].definition)) == ("", {})
        grid = get_world(GRID)
        for i in (1, 2):
            assert versions[i].world_fingerprint == grid.fingerprint
            assert _json(versions[i].world_package_versions) == grid.package_versions
            assert _json(versions[i].world_warnings) == []
        assert versions[3].world_fingerprint == ""
        migrate.downgrade(db, "0003")
        assert {"definition", "world_fingerprint", "package_versions"}.isdisjoint(
            _columns(db, "worlds")
        )
        assert "world_fingerprint" not in _columns(db, "skill_versions")
        with db.engine.connect() as conn:
            assert conn.execute(sa.text("SELECT count(*) FROM skill_versions")).scalar() == 3
            assert conn.execute(sa.text("SELECT count(*) FROM worlds")).scalar() == 3
        migrate.upgrade(db)
        assert migrate.is_at_head(db)
    finally:
        db.dispose()


def _json(value: Any) -> Any:
    """A JSON column's value as read by a text query (SQLite gives the text)."""
    return json.loads(value) if isinstance(value, str) else value


def test_registration_brings_a_world_row_to_the_server_definition(
    registry: Registry, bundle_factory: Any, tmp_path: Path
) -> None:
    save_bundle(bundle_factory(), tmp_path / "a.zip")
    registry.register_bundle(tmp_path / "a.zip")
    grid = get_world(GRID)
    with registry.db.session(write=True) as s:
        row = s.get_one(WorldRow, GRID)
        assert row.world_fingerprint == grid.fingerprint
        assert row.definition == grid.definition.to_json()
        row.world_fingerprint, row.definition, row.package_versions = "e" * 64, {}, {}
    save_bundle(bundle_factory(seed=3), tmp_path / "b.zip")
    version = registry.register_bundle(tmp_path / "b.zip")
    assert version.world_fingerprint == grid.fingerprint
    with registry.db.session() as s:
        row = s.get_one(WorldRow, GRID)
        assert (row.world_fingerprint, row.definition) == (
            grid.fingerprint,
            grid.definition.to_json(),
        )
        assert row.package_versions == grid.package_versions
