"""``GET .../versions/{v}/validations`` and ``GET /compositions/{id}/validations``: newest
first, paged as the other lists, 404 for what does not exist (SQLite and PostgreSQL).

The validations are queued with no worker to run them: a listing shows them whatever their
state (``tests/api/test_validations.py`` runs real ones).
"""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.config import Settings
from skillbank.registry.models import CompositionRow, utcnow
from skillbank.registry.validations import ValidationStore
from skillbank.skills.bundle import save_bundle

V1 = "/api/v1"


@pytest.fixture
def api_settings(database_url: str, tmp_path: Path) -> Settings:
    """No job worker: the queued validations stay queued."""
    return Settings(database_url=database_url, workers=0, temp_dir=str(tmp_path / "tmp"))


def _queue(app: FastAPI, n: int, **target: Any) -> list[str]:
    store = ValidationStore(app.state.registry.db)
    return [store.create(options={"episodes": i + 1}, **target).id for i in range(n)]


def _ids(client: TestClient, url: str, **params: Any) -> tuple[list[str], int]:
    answer = client.get(url, params=params)
    assert answer.status_code == 200, answer.text
    page = answer.json()
    return [v["id"] for v in page["data"]], page["count"]


def test_a_versions_validations_newest_first_and_paged(
    app: FastAPI, client: TestClient, bundle_factory: Any, tmp_path: Path, error_of: Any
) -> None:
    registry = app.state.registry
    for seed in (0, 1):
        save_bundle(bundle_factory(seed=seed), tmp_path / f"{seed}.zip")
        registry.register_bundle(tmp_path / f"{seed}.zip")
    first = _queue(app, 3, version_id=registry.get_version("reach_b", 1).id)
    other = _queue(app, 1, version_id=registry.get_version("reach_b", 2).id)
    url = f"{V1}/skills/reach_b/versions/1/validations"
    assert _ids(client, url) == (first[::-1], 3)
    assert _ids(client, url, limit=2) == (first[::-1][:2], 3)
    assert _ids(client, url, offset=2, limit=2) == (first[:1], 3)
    assert _ids(client, url, offset=3) == ([], 3)
    assert _ids(client, f"{V1}/skills/reach_b/versions/latest/validations") == (other, 1)
    page = client.get(url).json()
    assert [v["options"]["episodes"] for v in page["data"]] == [3, 2, 1]
    assert all(v["skill"] == "reach_b" and v["version"] == 1 for v in page["data"])
    missing = client.get(f"{V1}/skills/reach_b/versions/7/validations")
    assert missing.status_code == 404 and error_of(missing)["code"] == "skill_not_found"
    assert client.get(url, params={"limit": 0}).status_code == 422
    assert client.get(url, params={"limit": 201}).status_code == 422


def test_a_compositions_validations_newest_first_and_paged(
    app: FastAPI, client: TestClient, error_of: Any
) -> None:
    cid = str(uuid.uuid4())
    with app.state.registry.db.session(write=True) as s:
        now = utcnow()
        s.add(
            CompositionRow(
                id=cid,
                formula="a & b",
                canonical_key=cid,
                method="max",
                options={},
                created_at=now,
                updated_at=now,
            )
        )
    queued = _queue(app, 3, composition_id=cid)
    url = f"{V1}/compositions/{cid}/validations"
    assert _ids(client, url) == (queued[::-1], 3)
    assert _ids(client, url, offset=1, limit=1) == (queued[1:2], 3)
    nobody = client.get(f"{V1}/compositions/{uuid.uuid4()}/validations")
    assert nobody.status_code == 404 and "no composition" in error_of(nobody)["message"]
    assert client.get(f"{V1}/compositions/not-an-id/validations").status_code == 422
