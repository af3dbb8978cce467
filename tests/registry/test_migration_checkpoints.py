"""Migration 0008 adds training checkpoints to a database with trainings, and its downgrade
removes them, the trainings and their runs kept."""

from __future__ import annotations

from datetime import UTC, datetime

import sqlalchemy as sa

from skillbank.registry import Database, migrate


def _tables(db: Database) -> sa.MetaData:
    meta = sa.MetaData()
    meta.reflect(db.engine)
    return meta


def test_checkpoints_come_and_go_with_0008_and_existing_runs_stay(database_url: str) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db, "0007")
        now = datetime.now(UTC)
        meta = _tables(db)
        with db.engine.begin() as conn:
            conn.execute(
                meta.tables["jobs"].insert(),
                {
                    "id": "j1", "kind": "training", "status": "running", "progress": 0.0,
                    "message": "", "payload": {}, "created_at": now, "updated_at": now,
                },
            )  # fmt: skip
            conn.execute(
                meta.tables["trainings"].insert(),
                {
                    "id": "t1", "name": "reach_b", "version_label": "", "world_id": "w",
                    "spec_text": "F b", "algorithm": "tabular_q", "config": {}, "budget": 10,
                    "seeds": [0], "request": {}, "status": "running", "created_at": now,
                    "updated_at": now,
                },
            )  # fmt: skip
            conn.execute(
                meta.tables["training_runs"].insert(),
                {
                    "id": "r1", "training_id": "t1", "seed": 0, "job_id": "j1", "steps_done": 5,
                    "curve": [], "attempts": 1, "created_at": now, "updated_at": now,
                },
            )  # fmt: skip
        migrate.upgrade(db, "0008")
        meta = _tables(db)
        with db.engine.begin() as conn:
            run = conn.execute(sa.select(meta.tables["training_runs"])).mappings().one()
            assert run["steps_done"] == 5 and run["history"] is None
            conn.execute(
                meta.tables["blobs"].insert(),
                {
                    "sha256": "a" * 64, "size": 1, "crc32": 0, "chunk_size": 1, "n_chunks": 1,
                    "created_at": now, "touched_at": now,
                },
            )  # fmt: skip
            conn.execute(
                meta.tables["training_checkpoints"].insert(),
                {
                    "id": "c1", "run_id": "r1", "kind": "state", "step": 5, "attempt": 1,
                    "blob_sha256": "a" * 64, "size": 1, "created_at": now,
                },
            )  # fmt: skip
        migrate.downgrade(db, "0007")
        meta = _tables(db)
        assert "training_checkpoints" not in meta.tables
        assert "history" not in meta.tables["training_runs"].columns
        with db.engine.connect() as conn:
            assert conn.execute(sa.select(meta.tables["training_runs"].c.id)).scalars().all() == [
                "r1"
            ]
        migrate.upgrade(db)
        assert migrate.is_at_head(db)
    finally:
        db.dispose()
