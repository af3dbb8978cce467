"""Migration 0003 fills the fingerprint of every existing version from its stored FSPA."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa

from skillbank.automata.language import fingerprint_of_document
from skillbank.registry import Database, migrate


def test_upgrade_fills_fingerprints_of_existing_versions(
    database_url: str, bundle_factory: Any
) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db, "0002")
        now = datetime.now(UTC)
        specs = {"rg": "F r & F g", "gr": "F(r & F g) | F(g & F r)", "b": "F b"}
        meta = sa.MetaData()
        meta.reflect(db.engine)
        with db.engine.begin() as conn:
            manifest = bundle_factory().manifest
            conn.execute(
                meta.tables["worlds"].insert(),
                {"id": manifest.world_id, "signature": manifest.signature, "created_at": now},
            )
            for i, (name, spec) in enumerate(specs.items(), start=1):
                m = bundle_factory(name=name, spec=spec).manifest
                conn.execute(
                    meta.tables["skills"].insert(),
                    {"id": i, "name": name, "next_version": 2, "created_at": now},
                )
                conn.execute(
                    meta.tables["skill_versions"].insert(),
                    {
                        "id": i, "skill_id": i, "version": 1, "version_label": "",
                        "spec_text": spec, "canonical_spec": spec, "fspa": m.fspa,
                        "world_id": m.world_id,
                        "observation_space": {}, "action_space": {}, "algorithm": "tabular_q",
                        "config": {}, "discount": 0.95, "reward_mode": "indicator",
                        "critic_kind": "tabular", "critic_arch": {}, "actor_kind": None,
                        "actor_arch": None, "training_record": {}, "bundle_sha256": "0" * 64,
                        "bundle_size": 1, "created_at": now, "created_by": None,
                        "archived": False,
                    },
                )  # fmt: skip
        migrate.upgrade(db)
        with db.engine.connect() as conn:
            rows = dict(conn.execute(sa.text("SELECT id, fingerprint FROM skill_versions")).all())
        docs = {i: bundle_factory(name=n, spec=s).manifest.fspa for i, (n, s) in
                enumerate(specs.items(), start=1)}  # fmt: skip
        assert rows == {i: fingerprint_of_document(doc) for i, doc in docs.items()}
        assert rows[1] == rows[2] != rows[3]
        migrate.downgrade(db, "0002")
        assert "fingerprint" not in {
            c["name"] for c in sa.inspect(db.engine).get_columns("skill_versions")
        }
    finally:
        db.dispose()
