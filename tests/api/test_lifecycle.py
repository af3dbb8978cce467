"""The whole skill lifecycle through HTTP: TestClient, then a real uvicorn with the client."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from skillbank.client import Client
from skillbank.errors import AuthError, ConflictError, PermissionDeniedError, SkillNotFoundError
from skillbank.registry.models import CompositionOperandRow, CompositionRow
from skillbank.skills.bundle import load_bundle, save_bundle

V1 = "/api/v1"


def _upload(client: TestClient, path: Path, headers: dict[str, str]) -> Any:
    with open(path, "rb") as fh:
        return client.post(
            f"{V1}/skills", files={"bundle": ("b.zip", fh, "application/zip")}, headers=headers
        )


def test_lifecycle_with_test_client(
    client: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
) -> None:
    health = client.get(f"{V1}/healthz").json()
    assert health["status"] == "ok" and health["schema_revision"] == health["schema_head"]
    worlds = client.get(f"{V1}/worlds").json()
    assert "skillbank/GridWorld-v0" in [w["id"] for w in worlds["data"]]

    digest = save_bundle(bundle_factory(with_actor=True, replay_scale=200), tmp_path / "b1.zip")
    save_bundle(bundle_factory(seed=7), tmp_path / "b2.zip")
    assert error_of(_upload(client, tmp_path / "b1.zip", {}))["code"] == "unauthorized"
    assert error_of(_upload(client, tmp_path / "b1.zip", auth["read"]))["code"] == "forbidden"
    created = _upload(client, tmp_path / "b1.zip", auth["write"])
    assert created.status_code == 201, created.text
    v1 = created.json()
    assert (v1["name"], v1["version"], v1["bundle_sha256"]) == ("reach_b", 1, digest)
    assert v1["created_by"] == "write-token"
    assert created.headers["location"] == f"{V1}/skills/reach_b/versions/1"
    assert _upload(client, tmp_path / "b2.zip", auth["admin"]).json()["version"] == 2

    listing = client.get(
        f"{V1}/skills", params={"predicate": "b", "world": "skillbank/GridWorld-v0"}
    )
    assert listing.json()["count"] == 1
    assert client.get(f"{V1}/skills", params={"predicate": "r"}).json() == {"data": [], "count": 0}
    skill = client.get(f"{V1}/skills/reach_b").json()
    assert (skill["latest"], [v["version"] for v in skill["versions"]]) == (2, [1, 2])

    assert client.get(f"{V1}/skills/reach_b/versions/latest").json()["version"] == 2
    put = client.put(
        f"{V1}/skills/reach_b/aliases/production", json={"version": 1}, headers=auth["write"]
    )
    assert put.status_code == 200 and put.json()["aliases"] == ["production"]
    assert client.get(f"{V1}/skills/reach_b/versions/production").json()["version"] == 1

    fspa = client.get(f"{V1}/skills/reach_b/versions/1/fspa")
    assert fspa.json() == load_bundle(tmp_path / "b1.zip").manifest.fspa
    dot = client.get(f"{V1}/skills/reach_b/versions/1/fspa", params={"format": "dot"})
    assert dot.headers["content-type"].startswith("text/vnd.graphviz") and "digraph" in dot.text

    zip_bytes = (tmp_path / "b1.zip").read_bytes()
    download = client.get(f"{V1}/skills/reach_b/versions/production/bundle")
    assert download.status_code == 200 and download.content == zip_bytes
    assert download.headers["etag"] == f'"{digest}"'
    part = client.get(f"{V1}/skills/reach_b/versions/1/bundle", headers={"Range": "bytes=100-5099"})
    assert part.status_code == 206 and part.content == zip_bytes[100:5100]
    assert part.headers["content-range"] == f"bytes 100-5099/{len(zip_bytes)}"
    tail = client.get(f"{V1}/skills/reach_b/versions/1/bundle", headers={"Range": "bytes=-10"})
    assert tail.content == zip_bytes[-10:]
    cached = client.get(
        f"{V1}/skills/reach_b/versions/1/bundle", headers={"If-None-Match": f'"{digest}"'}
    )
    assert cached.status_code == 304

    archived = client.delete(f"{V1}/skills/reach_b/versions/2", headers=auth["write"])
    assert archived.status_code == 200 and archived.json()["archived"] is True
    assert client.get(f"{V1}/skills/reach_b/versions/latest").json()["version"] == 1


def test_archiving_a_composed_version_is_refused(
    client: TestClient,
    app: Any,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
) -> None:
    save_bundle(bundle_factory(), tmp_path / "b.zip")
    version_id = app.state.registry.register_bundle(tmp_path / "b.zip").id
    with app.state.registry.session(write=True) as s:
        s.add(
            CompositionRow(
                id="c1", formula="reach_b", canonical_key="reach_b", method="m", options={}
            )
        )
        s.flush()
        s.add(CompositionOperandRow(composition_id="c1", position=0, version_id=version_id))
    answer = client.delete(f"{V1}/skills/reach_b/versions/1", headers=auth["write"])
    assert answer.status_code == 409
    assert error_of(answer)["details"]["compositions"] == ["c1"]


@pytest.mark.slow
def test_lifecycle_with_uvicorn_and_the_client(
    live_server: str, secrets: dict[str, str], bundle_factory: Any, tmp_path: Path
) -> None:
    digest = save_bundle(bundle_factory(replay_scale=300), tmp_path / "dir")
    with Client(live_server) as anonymous, pytest.raises(AuthError):
        anonymous.register_skill(tmp_path / "dir")
    with Client(live_server, token=secrets["read"]) as reader, pytest.raises(PermissionDeniedError):
        reader.register_skill(tmp_path / "dir")
    with Client(live_server, token=secrets["write"]) as writer:
        assert writer.health().status == "ok"
        version = writer.register_skill(tmp_path / "dir")
        assert (version.version, version.bundle_sha256) == (1, digest)
        assert writer.list_skills(prefix="reach").count == 1
        assert writer.get_skill("reach_b").latest == 1
        assert writer.get_version("reach_b", 1).predicates == ["b"]
        assert writer.set_alias("reach_b", "stable", 1).aliases == ["stable"]
        path = writer.download_bundle("reach_b", "stable", tmp_path)
        assert path.name == "reach_b-v1.zip"
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
        assert load_bundle(path).manifest.name == "reach_b"
        with pytest.raises(SkillNotFoundError) as err:
            writer.get_skill("reach_bb")
        assert err.value.close_matches == ["reach_b"]
        with pytest.raises(ConflictError):
            writer.set_alias("reach_b", "latest", 1)
