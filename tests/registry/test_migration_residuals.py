"""Migration 0006 fills the residual index from every existing version's stored FSPA."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa

from skillbank.automata.language import language_of_document
from skillbank.automata.residual import residual_fingerprints
from skillbank.registry import Database, migrate

SPECS = {"seq": "F(r & F g)", "tail": "F g", "safe": "G !b & F r"}


def _fill_0005(db: Database, bundle_factory: Any) -> dict[int, dict[str, Any]]:
    """Versions as a registry at 0005 holds them; their FSPA documents by id."""
    now = datetime.now(UTC)
    meta = sa.MetaData()
    meta.reflect(db.engine)
    m = bundle_factory().manifest
    docs = {}
    with db.engine.begin() as conn:
        conn.execute(
            meta.tables["worlds"].insert(),
            {
                "id": m.world_id, "signature": m.signature, "created_at": now,
                "definition": {}, "world_fingerprint": "w" * 64, "package_versions": {},
            },
        )  # fmt: skip
        for i, (name, spec) in enumerate(SPECS.items(), start=1):
            docs[i] = bundle_factory(name=name, spec=spec).manifest.fspa
            conn.execute(
                meta.tables["skills"].insert(),
                {"id": i, "name": name, "next_version": 2, "created_at": now},
            )
            conn.execute(
                meta.tables["skill_versions"].insert(),
                {
                    "id": i, "skill_id": i, "version": 1, "version_label": "",
                    "spec_text": spec, "canonical_spec": spec, "fspa": docs[i],
                    "world_id": m.world_id, "observation_space": {}, "action_space": {},
                    "algorithm": "tabular_q", "config": {}, "discount": 0.95,
                    "reward_mode": "indicator", "critic_kind": "tabular", "critic_arch": {},
                    "actor_kind": None, "actor_arch": None, "training_record": {},
                    "bundle_sha256": "0" * 64, "bundle_size": 1, "created_at": now,
                    "created_by": None, "archived": i == 3, "fingerprint": "f" * 64,
                    "world_fingerprint": "w" * 64, "world_package_versions": {},
                    "world_warnings": [], "lineage": None, "finetuned_from": None,
                },
            )  # fmt: skip
    return docs


def _residual_rows(db: Database) -> list[tuple[int, int, str, bool]]:
    with db.engine.connect() as conn:
        rows = conn.execute(
            sa.text(
                "SELECT version_id, state, fingerprint, accepting FROM version_residuals "
                "ORDER BY version_id, state"
            )
        ).all()
    return [(int(v), int(q), str(fp), bool(acc)) for v, q, fp, acc in rows]


def test_upgrade_fills_residuals_of_existing_versions_and_downgrade_drops_them(
    database_url: str, bundle_factory: Any
) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db, "0005")
        docs = _fill_0005(db, bundle_factory)
        migrate.upgrade(db)
        assert migrate.is_at_head(db)
        expected = []
        for vid, doc in docs.items():  # archived versions too: archiving is reversible
            lang = language_of_document(doc)
            for q, fp in enumerate(residual_fingerprints(lang)):
                expected.append((vid, q, fp, bool(lang.accepting[q])))
        rows = _residual_rows(db)
        assert rows == expected
        assert len({vid for vid, *_ in rows}) == 3
        # the state after r of F(r & F g) and the start of F g: one residual
        assert {fp for v, q, fp, _ in rows if v == 1 and q == 1} == {
            fp for v, q, fp, _ in rows if v == 2 and q == 0
        }
        migrate.downgrade(db, "0005")
        assert "version_residuals" not in sa.inspect(db.engine).get_table_names()
        migrate.upgrade(db)
        assert _residual_rows(db) == expected
    finally:
        db.dispose()


def test_upgrade_of_an_empty_registry(database_url: str) -> None:
    db = Database(database_url)
    try:
        migrate.upgrade(db, "0005")
        migrate.upgrade(db)
        assert _residual_rows(db) == []
        indexes = sa.inspect(db.engine).get_indexes("version_residuals")
        assert [i["column_names"] for i in indexes] == [["fingerprint"]]
    finally:
        db.dispose()
