"""Processes that start together on a fresh SQLite file migrate it once, and all succeed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import sqlalchemy as sa

from skillbank.registry import Database, migrate

SCRIPT = """
import sys
from skillbank.api.app import prepare_database
from skillbank.config import Settings
from skillbank.registry import Registry
registry = Registry.from_settings(Settings(database_url=sys.argv[1]))
prepare_database(registry)
print("ready")
"""


def test_simultaneous_starts_on_a_fresh_file_all_succeed(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", SCRIPT, url],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(4)
    ]
    results = [p.communicate(timeout=120) for p in processes]
    for p, (out, err) in zip(processes, results, strict=True):
        assert p.returncode == 0, err
        assert out.strip() == "ready"
    db = Database(url)
    try:
        assert migrate.is_at_head(db)
        with db.engine.connect() as conn:
            versions = conn.execute(sa.text("select count(*) from alembic_version")).scalar()
        assert versions == 1
    finally:
        db.dispose()
