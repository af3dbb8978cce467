"""Every error path of the API answers a 4xx with the one JSON error shape."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.api.errors import STATUS_BY_ERROR, status_for
from skillbank.config import Settings
from skillbank.errors import (
    DatabaseError,
    SkillbankError,
    SkillNotFoundError,
    UnknownPredicateError,
)
from skillbank.skills.bundle import SkillBundle, save_bundle

V1 = "/api/v1"


@pytest.fixture
def registered(
    client: TestClient, auth: dict[str, dict[str, str]], bundle_factory: Any, tmp_path: Path
) -> Path:
    path = tmp_path / "ok.zip"
    save_bundle(bundle_factory(), path)
    with open(path, "rb") as fh:
        assert (
            client.post(f"{V1}/skills", files={"bundle": fh}, headers=auth["write"]).status_code
            == 201
        )
    return path


def _post_bytes(client: TestClient, data: bytes, headers: dict[str, str]) -> Any:
    return client.post(f"{V1}/skills", files={"bundle": ("b.zip", data)}, headers=headers)


def _rezip(path: Path, edit: Any) -> bytes:
    with zipfile.ZipFile(path) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    edit(entries)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("method", "url", "kwargs", "status", "code"),
    [
        ("GET", "/skills/nope", {}, 404, "skill_not_found"),
        ("GET", "/skills/reach_b/versions/9", {}, 404, "skill_not_found"),
        ("GET", "/skills/reach_b/versions/prod", {}, 404, "skill_not_found"),
        ("GET", "/skills/bad%20name", {}, 422, "validation_error"),
        ("GET", "/skills", {"params": {"limit": 0}}, 422, "validation_error"),
        ("GET", "/skills", {"params": {"prefix": "a\x00"}}, 422, "validation_error"),
        (
            "GET",
            "/skills/reach_b/versions/1/fspa",
            {"params": {"format": "svg"}},
            422,
            "validation_error",
        ),
        (
            "GET",
            "/skills/reach_b/versions/1/bundle",
            {"headers": {"Range": "bytes=999999999-"}},
            416,
            "range_not_satisfiable",
        ),
        ("GET", "/no/such/route", {}, 404, "not_found"),
        ("PATCH", "/skills/reach_b", {}, 405, "method_not_allowed"),
        ("GET", "/skills", {"headers": {"Authorization": "Bearer wrong"}}, 401, "unauthorized"),
        ("PUT", "/skills/reach_b/aliases/prod", {"json": {"version": 1}}, 401, "unauthorized"),
        ("DELETE", "/skills/reach_b/versions/1", {}, 401, "unauthorized"),
        (
            "PUT",
            "/skills/reach_b/aliases/prod",
            {"json": {"version": 1}, "scope": "read"},
            403,
            "forbidden",
        ),
        (
            "PUT",
            "/skills/reach_b/aliases/prod",
            {"json": {"version": 0}, "scope": "write"},
            422,
            "validation_error",
        ),
        (
            "PUT",
            "/skills/reach_b/aliases/prod",
            {"content": b"{", "scope": "write"},
            422,
            "validation_error",
        ),
        (
            "PUT",
            "/skills/reach_b/aliases/latest",
            {"json": {"version": 1}, "scope": "write"},
            409,
            "conflict",
        ),
        (
            "PUT",
            "/skills/reach_b/aliases/prod",
            {"json": {"version": 5}, "scope": "write"},
            404,
            "skill_not_found",
        ),
        ("DELETE", "/skills/nope/versions/1", {"scope": "write"}, 404, "skill_not_found"),
        ("POST", "/skills", {"json": {"a": 1}, "scope": "write"}, 422, "validation_error"),
        (
            "POST",
            "/skills",
            {"files": {"other": ("x", b"x")}, "scope": "write"},
            422,
            "validation_error",
        ),
        (
            "POST",
            "/skills",
            {"files": {"bundle": ("b.zip", b"not a zip")}, "scope": "write"},
            422,
            "artifact_error",
        ),
    ],
)
def test_error_paths(
    client: TestClient,
    auth: dict[str, dict[str, str]],
    registered: Path,
    error_of: Any,
    method: str,
    url: str,
    kwargs: dict[str, Any],
    status: int,
    code: str,
) -> None:
    kwargs = dict(kwargs)
    scope = kwargs.pop("scope", None)
    headers = {**kwargs.pop("headers", {}), **(auth[scope] if scope else {})}
    answer = client.request(method, f"{V1}{url}", headers=headers, **kwargs)
    assert answer.status_code == status, answer.text
    assert error_of(answer)["code"] == code
    if status == 401:
        assert answer.headers["www-authenticate"] == "Bearer"


def test_unknown_skill_answer_lists_close_matches(
    client: TestClient, registered: Path, error_of: Any
) -> None:
    error = error_of(client.get(f"{V1}/skills/reach_bb"))
    assert error["details"]["close_matches"] == ["reach_b"]
    assert "did you mean 'reach_b'" in error["message"]


def test_corrupt_bundles_are_refused_with_the_reason(
    client: TestClient, auth: dict[str, dict[str, str]], registered: Path, error_of: Any
) -> None:
    def flip(entries: dict[str, bytes]) -> None:
        data = bytearray(entries["critic.safetensors"])
        data[-1] ^= 0xFF
        entries["critic.safetensors"] = bytes(data)

    def schema(entries: dict[str, bytes]) -> None:
        manifest = json.loads(entries["manifest.json"])
        manifest["schema_version"] = 9
        entries["manifest.json"] = json.dumps(manifest).encode()

    def traversal(entries: dict[str, bytes]) -> None:
        entries["../evil.safetensors"] = b"x"

    for edit, needle in [(flip, "corrupt"), (schema, "schema_version 9"), (traversal, "escapes")]:
        answer = _post_bytes(client, _rezip(registered, edit), auth["write"])
        assert answer.status_code == 422
        error = error_of(answer)
        assert error["code"] == "artifact_error" and needle in error["message"]
    assert client.get(f"{V1}/skills/reach_b").json()["latest"] == 1


def test_spec_problems_are_422(
    client: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
) -> None:
    bundle = bundle_factory()
    bad = SkillBundle(
        bundle.manifest.model_copy(update={"spec": "F q"}), bundle.critic, None, bundle.replay
    )
    save_bundle(bad, tmp_path / "bad.zip")
    answer = _post_bytes(client, (tmp_path / "bad.zip").read_bytes(), auth["write"])
    assert answer.status_code == 422 and error_of(answer)["code"] == UnknownPredicateError.code
    wrong = bundle_factory(fspa=bundle_factory(name="x", spec="F r").manifest.fspa)
    save_bundle(wrong, tmp_path / "wrong.zip")
    answer = _post_bytes(client, (tmp_path / "wrong.zip").read_bytes(), auth["write"])
    assert answer.status_code == 422 and "FSPA differs" in error_of(answer)["message"]


def test_oversized_upload_is_413(
    client: TestClient, auth: dict[str, dict[str, str]], api_settings: Settings, error_of: Any
) -> None:
    big = b"\0" * (api_settings.max_upload_bytes + 1)
    answer = _post_bytes(client, big, auth["write"])
    assert answer.status_code == 413 and error_of(answer)["code"] == "limit_exceeded"


def test_oversized_streamed_upload_without_length_is_413(
    client: TestClient, auth: dict[str, dict[str, str]], api_settings: Settings, error_of: Any
) -> None:
    boundary = "xyz"

    def body() -> Any:
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="bundle"; '
            'filename="b.zip"\r\n\r\n'
        ).encode()
        for _ in range(api_settings.max_upload_bytes // (1 << 20) + 2):
            yield b"\0" * (1 << 20)
        yield f"\r\n--{boundary}--\r\n".encode()

    headers = {**auth["write"], "Content-Type": f"multipart/form-data; boundary={boundary}"}
    answer = client.post(f"{V1}/skills", content=body(), headers=headers)
    assert answer.status_code == 413 and error_of(answer)["code"] == "limit_exceeded"


def test_reads_need_a_token_when_anonymous_reads_are_off(
    api_settings: Settings, auth: dict[str, dict[str, str]], app: Any, error_of: Any
) -> None:
    closed = create_app(
        api_settings.model_copy(update={"allow_anonymous_reads": False}), app.state.registry
    )
    with TestClient(closed) as c:
        assert error_of(c.get(f"{V1}/skills"))["code"] == "unauthorized"
        assert c.get(f"{V1}/skills", headers=auth["read"]).status_code == 200


def test_a_revoked_token_is_refused_and_its_scopes_are_its_own(
    client: TestClient, app: Any, secrets: dict[str, str], error_of: Any
) -> None:
    from skillbank.registry import tokens

    db = app.state.registry.db
    read = {"Authorization": f"Bearer {secrets['read']}"}
    assert client.get(f"{V1}/skills", headers=read).status_code == 200
    answer = client.put(f"{V1}/skills/x/aliases/prod", json={"version": 1}, headers=read)
    assert answer.status_code == 403 and error_of(answer)["details"]["needed"] == "write"
    (info,) = [t for t in tokens.list_tokens(db) if t.name == "read-token"]
    assert info.scopes == frozenset({"read"})
    tokens.revoke_token(db, info.id)
    answer = client.get(f"{V1}/skills", headers=read)
    assert answer.status_code == 401 and error_of(answer)["code"] == "unauthorized"


def test_status_table_covers_every_domain_error() -> None:
    def subclasses(cls: type) -> list[type]:
        return [cls, *(s for sub in cls.__subclasses__() for s in subclasses(sub))]

    for cls in subclasses(SkillbankError):
        exc = cls.__new__(cls)
        assert 400 <= status_for(exc) < 600
    assert STATUS_BY_ERROR[SkillNotFoundError] == 404
    assert STATUS_BY_ERROR[DatabaseError] == 503


def test_serve_upgrades_sqlite_and_refuses_an_old_postgres_schema(database_url: str) -> None:
    settings = Settings(database_url=database_url)
    if database_url.startswith("sqlite"):
        app = create_app(settings)  # SQLite: upgraded on the spot
        with TestClient(app) as c:
            assert c.get(f"{V1}/healthz").json()["status"] == "ok"
        app.state.registry.db.dispose()
        return
    with pytest.raises(DatabaseError, match="run `skillbank db upgrade`"):
        create_app(settings)
