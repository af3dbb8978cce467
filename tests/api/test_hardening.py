"""Hostile input through HTTP: a 4xx with the error shape, and nothing stored, never a 500.

Each test runs on SQLite and on PostgreSQL. "Nothing stored" is checked on the tables an
accepted request would have written: skills, versions, blobs, compositions and jobs. Bodies
that must not be read are checked by driving the ASGI app directly and counting what it pulls;
``tests/attack`` repeats the attacks against a real ``skillbank serve``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import hashlib
import importlib
import json
import shutil
import stat
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hostile import counts, deep_header, deep_manifest, rezip, with_modes, zip_bytes

from skillbank.api import create_app
from skillbank.bounds import MAX_DB_INT, MAX_NESTING_DEPTH
from skillbank.config import Settings
from skillbank.errors import ArtifactError, InvalidRequestError
from skillbank.registry import tokens
from skillbank.runtime import load_policy
from skillbank.skills.bundle import SkillBundle, save_bundle

V1 = "/api/v1"
ErrorOf = Callable[[Any], dict[str, Any]]


@pytest.fixture
def strict(app: FastAPI) -> Iterator[TestClient]:
    """A client that sees a server error as a 500 answer rather than as a raised exception."""
    with TestClient(app, raise_server_exceptions=False) as client:
        yield client


@pytest.fixture(scope="module")
def solved() -> dict[str, SkillBundle]:
    """Exactly solved grid-world skills (value iteration), which compose and validate."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(discount=0.95, tol=1e-6, eval_episodes=4)
    specs = {"reach_b": "F b", "reach_r": "F r", "reach_g": "F g"}
    return {
        name: to_bundle(train_skill("skillbank/GridWorld-v0", spec, config), name)
        for name, spec in specs.items()
    }


def _counts(app: FastAPI) -> dict[str, int]:
    return counts(app.state.registry.db)


def _register(app: FastAPI, bundle: SkillBundle, tmp_path: Path) -> None:
    path = tmp_path / f"{bundle.manifest.name}-{time.monotonic_ns()}.zip"
    save_bundle(bundle, path)
    app.state.registry.register_bundle(path)


def _upload(client: TestClient, data: bytes, auth: dict[str, dict[str, str]]) -> Any:
    return client.post(f"{V1}/skills", files={"bundle": ("b.zip", data)}, headers=auth["write"])


def _alternating(levels: int, refs: tuple[str, str, str]) -> str:
    """``a & (b | (a & ...(c)))`` with ``levels`` nested parentheses."""
    a, b, c = refs
    text = c
    for level in range(levels):
        text = f"{a if level % 2 else b} {'&' if level % 2 else '|'} ({text})"
    return text


def _refused(
    answer: Any, error_of: ErrorOf, code: str, before: dict[str, int], app: FastAPI
) -> dict[str, Any]:
    assert answer.status_code == 422, answer.text
    error = error_of(answer)
    assert error["code"] == code, error
    assert _counts(app) == before
    return error


# -- class 2: nesting ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "formula",
    [
        "(" * 1990 + "reach_b" + ")" * 1990,
        "(" * (MAX_NESTING_DEPTH + 1) + "reach_b" + ")" * (MAX_NESTING_DEPTH + 1),
        _alternating(300, ("reach_b", "reach_b", "reach_b")),
        _alternating(MAX_NESTING_DEPTH + 1, ("reach_b", "reach_b", "reach_b")),
        "(" * 3999,
    ],
)
def test_deeply_nested_formula_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    formula: str,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    before = _counts(app)
    answer = strict.post(f"{V1}/compositions", json={"formula": formula}, headers=auth["write"])
    error = _refused(answer, error_of, "query_syntax_error", before, app)
    assert f"nested more than {MAX_NESTING_DEPTH} levels" in error["message"]
    opening = [column for column, char in enumerate(formula, 1) if char == "("]
    assert error["details"]["column"] == opening[MAX_NESTING_DEPTH]


def test_formula_nested_to_the_bound_composes(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    solved: dict[str, SkillBundle],
    tmp_path: Path,
) -> None:
    for bundle in solved.values():
        _register(app, bundle, tmp_path)
    formula = _alternating(MAX_NESTING_DEPTH, ("reach_b", "reach_r", "reach_g"))
    answer = strict.post(f"{V1}/compositions", json={"formula": formula}, headers=auth["write"])
    assert answer.status_code == 202, answer.text
    job_id = answer.json()["job"]["id"]
    deadline = time.monotonic() + 120
    while (job := strict.get(f"{V1}/jobs/{job_id}").json())["status"] not in (
        "succeeded",
        "failed",
    ):
        assert time.monotonic() < deadline, job
        time.sleep(0.05)
    assert job["status"] == "succeeded", job["error"]
    composition = strict.get(f"{V1}/compositions/{answer.json()['composition']['id']}")
    assert composition.status_code == 200
    assert strict.get(f"{V1}/compositions/{composition.json()['id']}/fspa").status_code == 200
    policy = load_policy(strict.get(f"{V1}/compositions/{composition.json()['id']}/policy").content)
    policy.reset(np.zeros(2))
    assert policy.act(np.zeros(2)) in range(5)


@pytest.mark.parametrize(
    "spec",
    [
        "(" * 1990 + "F b" + ")" * 1990,
        "!" * (MAX_NESTING_DEPTH + 1) + "b",
        "F b & (F r | " * 150 + "F g" + ")" * 150,
    ],
)
def test_deeply_nested_spec_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    spec: str,
) -> None:
    bundle = bundle_factory()
    deep = SkillBundle(
        bundle.manifest.model_copy(update={"spec": spec}), bundle.critic, None, bundle.replay
    )
    before = _counts(app)
    answer = _upload(strict, zip_bytes(deep, tmp_path), auth)
    error = _refused(answer, error_of, "spec_syntax_error", before, app)
    assert f"nested more than {MAX_NESTING_DEPTH} levels" in error["message"]


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (deep_manifest, "manifest.json nests 5000 levels deep"),
        (deep_header, "header of critic.safetensors nests 5001 levels deep"),
    ],
)
def test_deeply_nested_json_in_a_bundle_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    edit: Callable[[dict[str, bytes]], None],
    needle: str,
) -> None:
    data = rezip(zip_bytes(bundle_factory(), tmp_path), edit)
    before = _counts(app)
    error = _refused(_upload(strict, data, auth), error_of, "artifact_error", before, app)
    assert needle in error["message"]
    assert error["details"]["max_depth"] == MAX_NESTING_DEPTH


def test_manifest_nested_to_the_bound_is_stored_and_reads_back(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
) -> None:
    deep: Any = 1
    for _ in range(MAX_NESTING_DEPTH - 1):  # below the manifest, inside training_record
        deep = [deep]
    bundle = bundle_factory()
    record = {**bundle.manifest.training_record, "deep": deep}
    nested = SkillBundle(
        bundle.manifest.model_copy(update={"training_record": record}),
        bundle.critic,
        None,
        bundle.replay,
    )
    created = _upload(strict, zip_bytes(nested, tmp_path), auth)
    assert created.status_code == 201, created.text
    again = strict.get(f"{V1}/skills/reach_b/versions/1")
    assert again.status_code == 200 and again.json()["training_record"] == record


def _nested_options(levels: int, field: str = "formula") -> str:
    return f'{{"{field}": "reach_b", "options": {{"x": ' + "[" * levels + "]" * levels + "}}"


@pytest.mark.parametrize("levels", [MAX_NESTING_DEPTH, 990, 100_000])
@pytest.mark.parametrize("route", ["/compositions", "/validations"])
def test_a_json_body_nested_beyond_the_bound_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    levels: int,
    route: str,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    before = _counts(app)
    headers = {**auth["write"], "Content-Type": "application/json"}
    body = _nested_options(levels, "skill" if route == "/validations" else "formula")
    answer = strict.post(V1 + route, content=body, headers=headers)
    error = _refused(answer, error_of, "validation_error", before, app)
    assert error["details"] == {"depth": levels + 1, "max_depth": MAX_NESTING_DEPTH}
    assert f"the request body nests {levels + 1} levels deep" in error["message"]


def test_a_json_body_nested_to_the_bound_reaches_the_route(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    headers = {**auth["write"], "Content-Type": "application/json"}
    body = _nested_options(MAX_NESTING_DEPTH - 1)  # options, x and the arrays: the bound
    answer = strict.post(f"{V1}/compositions", content=body, headers=headers)
    assert answer.status_code in (200, 202, 422), answer.text
    assert "nests" not in answer.text  # whatever the route says of it, the guard let it pass


# -- class 4: integers that reach the database --------------------------------------------


@pytest.mark.parametrize(
    "formula",
    ["reach_b@9999999999", "reach_b@" + "9" * 30, f"reach_b & reach_b@{MAX_DB_INT + 1}"],
)
def test_version_number_beyond_a_database_integer_in_a_formula_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    formula: str,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    before = _counts(app)
    answer = strict.post(f"{V1}/compositions", json={"formula": formula}, headers=auth["write"])
    error = _refused(answer, error_of, "query_syntax_error", before, app)
    assert "out of range" in error["message"]
    assert error["details"]["column"] == formula.rindex("@") + 2


def test_version_number_at_the_bound_reaches_the_database(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    formula = f"reach_b@{MAX_DB_INT}"
    answer = strict.post(f"{V1}/compositions", json={"formula": formula}, headers=auth["write"])
    assert answer.status_code == 404 and error_of(answer)["code"] == "skill_not_found"
    answer = strict.get(f"{V1}/skills/reach_b/versions/{MAX_DB_INT}")
    assert answer.status_code == 404 and error_of(answer)["code"] == "skill_not_found"


@pytest.mark.parametrize("number", [str(MAX_DB_INT + 1), "9999999999", "9" * 30])
@pytest.mark.parametrize("route", ["", "/fspa", "/bundle"])
def test_version_number_beyond_a_database_integer_in_a_path_is_422(
    app: FastAPI,
    strict: TestClient,
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    number: str,
    route: str,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    answer = strict.get(f"{V1}/skills/reach_b/versions/{number}{route}")
    assert answer.status_code == 422, answer.text
    assert error_of(answer)["code"] == "validation_error"


def test_version_number_beyond_a_database_integer_in_a_body_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
) -> None:
    _register(app, bundle_factory(), tmp_path)
    before = _counts(app)
    for version in (MAX_DB_INT + 1, 10**30):
        answer = strict.put(
            f"{V1}/skills/reach_b/aliases/prod", json={"version": version}, headers=auth["write"]
        )
        _refused(answer, error_of, "validation_error", before, app)
    for body in ({"version": "9999999999"}, {"version": "9" * 30}, {"seed": MAX_DB_INT + 1}):
        answer = strict.post(
            f"{V1}/validations", json={"skill": "reach_b", **body}, headers=auth["write"]
        )
        _refused(answer, error_of, "validation_error", before, app)
    assert strict.get(f"{V1}/skills/reach_b").json()["aliases"] == {}


def test_the_registry_refuses_a_version_number_beyond_a_database_integer(
    app: FastAPI, bundle_factory: Any, tmp_path: Path
) -> None:
    _register(app, bundle_factory(), tmp_path)
    for number in (str(MAX_DB_INT + 1), "9" * 30, MAX_DB_INT + 1):
        with pytest.raises(InvalidRequestError, match="out of range"):
            app.state.registry.get_version("reach_b", number)


# -- class 7: links in zips ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("modes", "extra", "needle"),
    [
        ({"metrics.json": stat.S_IFLNK | 0o777}, {}, "'metrics.json' is a symbolic link"),
        ({"manifest.json": stat.S_IFLNK | 0o777}, {}, "'manifest.json' is a symbolic link"),
        ({"x": stat.S_IFLNK | 0o777}, {"x": b"/etc/passwd"}, "'x' is a symbolic link"),
        ({"metrics.json": stat.S_IFIFO | 0o644}, {}, "'metrics.json' is not a regular file"),
    ],
)
def test_zip_entries_marked_as_links_are_refused_at_upload(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    modes: dict[str, int],
    extra: dict[str, bytes],
    needle: str,
) -> None:
    data = zip_bytes(bundle_factory(), tmp_path)
    before = _counts(app)
    answer = _upload(strict, with_modes(data, modes, extra), auth)
    error = _refused(answer, error_of, "artifact_error", before, app)
    assert needle in error["message"]
    assert _upload(strict, with_modes(data, {}, {}), auth).status_code == 201


# -- class 9: conditional downloads and HEAD ----------------------------------------------


@pytest.mark.parametrize("tag", ["*", "{etag}", "W/{etag}", '"other", W/{etag}', '"x",{etag}'])
@pytest.mark.parametrize("method", ["GET", "HEAD"])
def test_if_none_match_gives_304_on_the_bundle(
    app: FastAPI, strict: TestClient, bundle_factory: Any, tmp_path: Path, tag: str, method: str
) -> None:
    _register(app, bundle_factory(), tmp_path)
    url = f"{V1}/skills/reach_b/versions/1/bundle"
    etag = strict.get(url).headers["etag"]
    answer = strict.request(
        method, url, headers={"If-None-Match": tag.format(etag=etag), "Range": "bytes=0-9"}
    )
    assert answer.status_code == 304 and answer.content == b""
    assert answer.headers["etag"] == etag


@pytest.mark.parametrize("tag", ['"other"', 'W/"other"'])
def test_if_none_match_that_does_not_match_gives_the_bundle(
    app: FastAPI, strict: TestClient, bundle_factory: Any, tmp_path: Path, tag: str
) -> None:
    _register(app, bundle_factory(), tmp_path)
    url = f"{V1}/skills/reach_b/versions/1/bundle"
    whole = strict.get(url)
    answer = strict.get(url, headers={"If-None-Match": tag})
    assert answer.status_code == 200 and answer.content == whole.content


def test_head_on_the_bundle_answers_like_get_without_a_body(
    app: FastAPI, strict: TestClient, bundle_factory: Any, tmp_path: Path, error_of: ErrorOf
) -> None:
    _register(app, bundle_factory(), tmp_path)
    url = f"{V1}/skills/reach_b/versions/1/bundle"
    got = strict.get(url)
    head = strict.head(url)
    assert head.status_code == 200 and head.content == b""
    for name in ("etag", "content-length", "content-type", "accept-ranges", "content-disposition"):
        assert head.headers[name] == got.headers[name], name
    assert int(head.headers["content-length"]) == len(got.content)
    ranged = strict.head(url, headers={"Range": "bytes=0-9"})  # Range is defined for GET only
    assert ranged.status_code == 200 and ranged.headers["content-length"] == str(len(got.content))
    assert strict.head(f"{V1}/skills/reach_b/versions/2/bundle").status_code == 404
    assert strict.head(f"{V1}/skills/reach_b/versions/9999999999/bundle").status_code == 422


# -- class 1: bodies bounded, access decided before the body is read ----------------------


class Exchange:
    """One request driven straight through the ASGI app, counting what the app pulls."""

    def __init__(self, chunks: Iterator[bytes]) -> None:
        self.chunks, self.pulled, self.bytes_pulled = chunks, 0, 0
        self.status = 0
        self.headers: dict[str, str] = {}
        self.body = b""

    async def receive(self) -> dict[str, Any]:
        self.pulled += 1
        chunk = next(self.chunks, None)
        if chunk is None:
            return {"type": "http.request", "body": b"", "more_body": False}
        self.bytes_pulled += len(chunk)
        return {"type": "http.request", "body": chunk, "more_body": True}

    async def send(self, message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            self.status = message["status"]
            self.headers = {k.decode(): v.decode() for k, v in message["headers"]}
        else:
            self.body += message.get("body", b"")

    def json(self) -> Any:
        return json.loads(self.body)


def _drive(
    app: FastAPI, method: str, path: str, headers: dict[str, str], chunks: Iterator[bytes]
) -> Exchange:
    exchange = Exchange(chunks)
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": [(k.lower().encode(), v.encode()) for k, v in headers.items()],
        "client": ("127.0.0.1", 1),
        "server": ("testserver", 80),
        "state": {},
    }
    asyncio.run(app(scope, exchange.receive, exchange.send))
    return exchange


def _stream(chunks: int = 64, piece: bytes = b"[" * 65536) -> Iterator[bytes]:
    """A body of 4 MiB in chunks of 64 KiB: beyond the JSON limit, within the upload limit."""
    for _ in range(chunks):
        yield piece


CHUNKED = {"Transfer-Encoding": "chunked", "Content-Type": "application/json"}


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("POST", "/compositions"),
        ("POST", "/validations"),
        ("PUT", "/skills/reach_b/aliases/prod"),
        ("POST", "/skills"),
    ],
)
@pytest.mark.parametrize("presented", [None, "Bearer not-a-token", "read"])
def test_a_write_without_a_valid_token_is_refused_before_its_body_is_read(
    app: FastAPI,
    secrets: dict[str, str],
    error_of: ErrorOf,
    method: str,
    path: str,
    presented: str | None,
) -> None:
    headers = dict(CHUNKED)
    if presented == "read":
        headers["Authorization"] = f"Bearer {secrets['read']}"
    elif presented is not None:
        headers["Authorization"] = presented
    before = _counts(app)
    answer = _drive(app, method, V1 + path, headers, _stream())
    expected = (403, "forbidden") if presented == "read" else (401, "unauthorized")
    assert (answer.status, error_of(answer)["code"]) == expected, answer.body
    assert answer.pulled == 0  # not one byte of the body was asked for
    assert answer.headers["connection"] == "close"
    assert _counts(app) == before


@pytest.mark.parametrize(("path", "limit"), [("/compositions", "body"), ("/skills", "upload")])
def test_a_declared_length_over_the_route_limit_is_413_before_the_body_is_read(
    app: FastAPI,
    api_settings: Any,
    auth: dict[str, dict[str, str]],
    error_of: ErrorOf,
    path: str,
    limit: str,
) -> None:
    from skillbank.api.upload import FORM_OVERHEAD

    bound = (
        api_settings.max_body_bytes
        if limit == "body"
        else api_settings.max_upload_bytes + FORM_OVERHEAD
    )
    kind = "multipart/form-data; boundary=x" if limit == "upload" else "application/json"
    headers = {**auth["write"], "Content-Type": kind, "Content-Length": str(bound + 1)}
    answer = _drive(app, "POST", V1 + path, headers, _stream())
    assert answer.status == 413, answer.body
    error = error_of(answer)
    assert error["code"] == "limit_exceeded" and error["details"]["limit"] == bound
    assert answer.pulled == 0
    assert answer.headers["connection"] == "close"
    del headers["Authorization"]  # access is decided first
    anonymous = _drive(app, "POST", V1 + path, headers, _stream())
    assert anonymous.status == 401 and anonymous.pulled == 0


def test_a_chunked_json_body_is_counted_as_it_arrives(
    app: FastAPI, api_settings: Any, auth: dict[str, dict[str, str]], error_of: ErrorOf
) -> None:
    before = _counts(app)
    headers = {**CHUNKED, **auth["write"]}
    answer = _drive(app, "POST", f"{V1}/compositions", headers, _stream())
    assert answer.status == 413, answer.body
    assert error_of(answer)["code"] == "limit_exceeded"
    assert api_settings.max_body_bytes < answer.bytes_pulled <= api_settings.max_body_bytes + 65536
    assert answer.headers["connection"] == "close"
    assert _counts(app) == before


@pytest.mark.parametrize("chunked", [False, True])
def test_a_json_body_at_the_limit_is_read_and_one_byte_more_is_413(
    app: FastAPI,
    strict: TestClient,
    api_settings: Any,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    chunked: bool,
) -> None:
    _register(app, bundle_factory(), tmp_path)

    def body(size: int) -> Any:
        text = json.dumps({"version": 1, "pad": ""})
        data = text.replace('""', '"' + "x" * (size - len(text)) + '"').encode()
        assert len(data) == size
        return iter([data[: size // 2], data[size // 2 :]]) if chunked else data

    headers = {**auth["write"], "Content-Type": "application/json"}
    url = f"{V1}/skills/reach_b/aliases/prod"
    fits = strict.put(url, content=body(api_settings.max_body_bytes), headers=headers)
    assert fits.status_code == 200, fits.text
    over = strict.put(url, content=body(api_settings.max_body_bytes + 1), headers=headers)
    assert over.status_code == 413 and error_of(over)["code"] == "limit_exceeded"


def test_an_upload_within_the_upload_limit_passes_the_body_limit(
    strict: TestClient,
    api_settings: Any,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
) -> None:
    data = zip_bytes(bundle_factory(replay_scale=4000), tmp_path)
    assert api_settings.max_body_bytes < len(data) < api_settings.max_upload_bytes
    assert _upload(strict, data, auth).status_code == 201


def test_the_token_is_looked_up_once_per_request(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from skillbank.api import deps

    lookups: list[str] = []
    real = deps.token_store.authenticate

    def counting(db: Any, secret: str) -> Any:
        lookups.append(secret)
        return real(db, secret)

    monkeypatch.setattr(deps.token_store, "authenticate", counting)
    answer = _upload(strict, zip_bytes(bundle_factory(), tmp_path), auth)
    assert answer.status_code == 201 and len(lookups) == 1
    answer = strict.put(
        f"{V1}/skills/reach_b/aliases/prod", json={"version": 1}, headers=auth["write"]
    )
    assert answer.status_code == 200 and len(lookups) == 2
    assert strict.get(f"{V1}/skills/reach_b", headers=auth["read"]).status_code == 200
    assert len(lookups) == 3


def test_a_request_head_over_the_limit_is_431_with_the_error_shape(
    strict: TestClient, api_settings: Any, error_of: ErrorOf
) -> None:
    limit = api_settings.max_header_bytes
    answer = strict.get(f"{V1}/healthz", headers={"X-Pad": "a" * limit})
    assert answer.status_code == 431
    error = error_of(answer)
    assert error["code"] == "request_header_fields_too_large"
    assert error["details"]["limit"] == limit
    assert strict.get(f"{V1}/healthz", headers={"X-Pad": "a" * (limit // 2)}).status_code == 200


# -- class 8: temporary files in the registry's own directory -----------------------------


def _leftover(directory: Path, name: str, size: int) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / name
    path.write_bytes(b"\0" * size)
    return path


def test_start_up_removes_the_temporary_files_of_dead_servers_only(
    api_settings: Any, app: FastAPI
) -> None:
    from skillbank.api import create_app

    scratch = app.state.registry.scratch
    assert scratch.path == Path(api_settings.temp_dir)
    dead = _leftover(scratch.path, "skillbank-upload-dead.zip", 1000)
    foreign = _leftover(scratch.path, "notes.txt", 10)
    with scratch.file() as (alive, handle):  # held by a live upload (this process)
        handle.write(b"in flight")
        again = create_app(api_settings, app.state.registry)
        assert not dead.exists()
        assert alive.exists() and foreign.exists()
    assert not alive.exists()
    again.state.registry.db.dispose()


def test_db_gc_removes_leftover_temporary_files_and_reports_them(
    database_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from skillbank.cli import main
    from skillbank.registry.scratch import default_temp_dir

    migrate_fresh(database_url)
    directory = default_temp_dir(database_url)
    if database_url.startswith("sqlite"):
        assert directory == tmp_path / "registry.tmp"
    left = [_leftover(directory, f"skillbank-upload-{i}.zip", 100 * (i + 1)) for i in range(3)]
    try:
        assert main(["db", "gc", "--database-url", database_url, "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["temp_files_removed"] == 3 and report["temp_bytes_removed"] == 600
        assert not any(path.exists() for path in left)
        assert main(["db", "gc", "--database-url", database_url, "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["temp_files_removed"] == 0
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def test_an_upload_is_written_to_a_locked_file_of_the_registry_directory(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    registry = app.state.registry
    seen: list[tuple[Path, int, int]] = []
    real = registry.register_bundle_outcome  # what the route calls

    def watching(path: Path, *args: Any, **kwargs: Any) -> Any:
        seen.append((path, path.stat().st_size, registry.scratch.clean().files_removed))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(registry, "register_bundle_outcome", watching)
    data = zip_bytes(bundle_factory(), tmp_path)
    assert _upload(strict, data, auth).status_code == 201
    [(path, size, cleaned)] = seen
    assert path.parent == registry.scratch.path and size == len(data)
    assert cleaned == 0  # a cleaner running meanwhile leaves it alone
    assert list(registry.scratch.path.iterdir()) == []  # and it is gone afterwards
    refused = _upload(strict, b"not a zip", auth)
    assert refused.status_code == 422 and list(registry.scratch.path.iterdir()) == []


def _finished(client: TestClient, job_id: str, within_s: float = 120.0) -> dict[str, Any]:
    """The job once it has succeeded or failed (polled)."""
    deadline = time.monotonic() + within_s
    while (job := client.get(f"{V1}/jobs/{job_id}").json())["status"] not in (
        "succeeded",
        "failed",
    ):
        assert time.monotonic() < deadline, job
        time.sleep(0.05)
    return dict(job)


def _awkward_record(text: str) -> Callable[[dict[str, bytes]], None]:
    """An edit putting ``text`` (raw JSON) in the manifest's training record, as "awkward"."""

    def edit(entries: dict[str, bytes]) -> None:
        manifest = entries["manifest.json"].decode()
        anchor = '"training_record": {'
        assert manifest.count(anchor) == 1
        entries["manifest.json"] = manifest.replace(anchor, f'{anchor}"awkward": {text}, ').encode()

    return edit


def _number_as_float(value: Any) -> Any:
    """A number as a float: PostgreSQL's JSONB keeps the decimal, so 1.7976931348623157e308
    comes back as the integer it denotes."""
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else value


_MANY_KEYS = {f"key{i}": i for i in range(50_000)}


_ASTRAL = "\U0001f600\U00010348\U0010ffff"


@pytest.mark.parametrize(
    ("text", "value"),
    [
        (json.dumps("a" * 2_000_000), "a" * 2_000_000),
        (json.dumps(_ASTRAL * 1000), _ASTRAL * 1000),  # written as escaped surrogate pairs
        (json.dumps(_ASTRAL, ensure_ascii=False), _ASTRAL),  # written as UTF-8
        (json.dumps(_MANY_KEYS), _MANY_KEYS),
        ("1" + "0" * 30, 10**30),
        ("1e-400", 0.0),
        ("1.7976931348623157e308", 1.7976931348623157e308),
        (r'{"": [], "\\u0000": "\\ud800"}', {"": [], "\\u0000": "\\ud800"}),  # escaped backslashes
    ],
)
def test_awkward_free_form_values_are_stored_and_every_read_answers(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    text: str,
    value: Any,
) -> None:
    data = rezip(zip_bytes(bundle_factory(), tmp_path), _awkward_record(text))
    created = _upload(strict, data, auth)
    assert created.status_code == 201, created.text[:500]
    again = strict.get(f"{V1}/skills/reach_b/versions/1")
    assert again.status_code == 200 and again.json() == created.json()
    assert _number_as_float(again.json()["training_record"]["awkward"]) == _number_as_float(value)
    skill = strict.get(f"{V1}/skills/reach_b")
    assert skill.status_code == 200 and skill.json()["latest"] == 1
    page = strict.get(f"{V1}/skills")
    assert page.status_code == 200 and [s["name"] for s in page.json()["data"]] == ["reach_b"]
    assert strict.get(f"{V1}/skills/reach_b/versions/1/bundle").status_code == 200


def test_an_astral_version_label_is_stored_and_read_back(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
) -> None:
    bundle = bundle_factory()
    label = _ASTRAL * 40  # 120 characters: within the 128 a label may have
    labelled = SkillBundle(
        bundle.manifest.model_copy(update={"version_label": label}),
        bundle.critic,
        None,
        bundle.replay,
        bundle.metrics,
    )
    created = _upload(strict, zip_bytes(labelled, tmp_path), auth)
    assert created.status_code == 201, created.text
    assert strict.get(f"{V1}/skills/reach_b/versions/1").json()["version_label"] == label
    listed = strict.get(f"{V1}/skills").json()["data"][0]["versions"]
    assert [v["version_label"] for v in listed] == [label]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("1e999", "the number 1e999 is out of the range of a double"),
        ("[1, -2e400]", "the number -2e400 is out of the range of a double"),
        ("NaN", "manifest.json is not valid JSON"),
        ("-Infinity", "manifest.json is not valid JSON"),
        (r'"\ud800"', "manifest.json holds a lone surrogate"),
        (r'"\udc00\ud800"', "manifest.json holds a lone surrogate"),
        (r'"\ud83d x"', "manifest.json holds a lone surrogate"),
        (r'"\\\ud800"', "manifest.json holds a lone surrogate"),  # an escaped backslash first
        (r'"a\u0000b"', "manifest.json holds U+0000"),
        (r'{"\u0000": 1}', "manifest.json holds U+0000"),
    ],
)
def test_free_form_values_no_store_can_hold_are_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    text: str,
    needle: str,
) -> None:
    data = rezip(zip_bytes(bundle_factory(), tmp_path), _awkward_record(text))
    before = _counts(app)
    error = _refused(_upload(strict, data, auth), error_of, "artifact_error", before, app)
    assert needle in error["message"], error
    assert strict.get(f"{V1}/skills/reach_b").status_code == 404


def test_a_version_that_does_not_render_is_not_stored(
    app: FastAPI, bundle_factory: Any, tmp_path: Path
) -> None:
    bundle = bundle_factory()
    path = tmp_path / "b.zip"
    save_bundle(bundle, path)
    seen: list[tuple[Any, Any]] = []

    def present(version: Any, skill: Any) -> None:
        seen.append((dict(version.training_record), skill.latest))
        raise ValueError("cannot render this")

    before = _counts(app)
    with pytest.raises(ArtifactError, match="could not be read back: ValueError: cannot render"):
        app.state.registry.register_bundle(path, present=present)
    assert seen == [(bundle.manifest.training_record, 1)]  # as read back, before the commit
    assert _counts(app) == before  # not even the blobs stayed
    assert app.state.registry.register_bundle(path).version == 1


def test_registration_over_http_renders_the_answers_of_the_reads_before_storing(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from skillbank.api import schemas
    from skillbank.api.routes import skills

    def unreadable(version: Any, skill: Any) -> bytes:  # what a lone surrogate would do
        return schemas.render_new_version(
            dataclasses.replace(version, training_record={"x": "\ud800"}), skill
        )

    _register(app, bundle_factory(), tmp_path)
    version, skill = (
        app.state.registry.get_version("reach_b", 1),
        app.state.registry.get_skill("reach_b"),
    )
    assert schemas.render_new_version(version, skill)
    with pytest.raises(UnicodeEncodeError):
        unreadable(version, skill)
    monkeypatch.setattr(skills, "render_new_version", unreadable)
    before = _counts(app)
    answer = _upload(strict, zip_bytes(bundle_factory(name="reach_r", spec="F r"), tmp_path), auth)
    error = _refused(answer, error_of, "artifact_error", before, app)
    assert "could not be read back: UnicodeEncodeError" in error["message"]
    assert strict.get(f"{V1}/skills/reach_r").status_code == 404


@contextmanager
def _limited_app(database_url: str, **fields: Any) -> Iterator[FastAPI]:
    """The test app with other settings (work limits, workers, deadlines)."""
    migrate_fresh(database_url)
    settings = Settings(database_url=database_url, chunk_size=64 * 1024, **fields)
    application = create_app(settings)
    try:
        yield application
    finally:
        application.state.registry.db.dispose()


def _conjunction(n: int) -> str:
    """``F (x < 1) & F (y < 1) & F (x < 2) & ...`` over ``n`` predicates: 2**n states."""
    atoms = [f"{'xy'[i % 2]} < {i // 2 + 1}" for i in range(n)]
    return " & ".join(f"F ({a})" for a in atoms)


def _claiming(bundle: SkillBundle, spec: str) -> SkillBundle:
    """The bundle with ``spec``, its FSPA document claiming that spec and its atoms."""
    from skillbank.automata.serialize import atoms_json
    from skillbank.sim import world_signature
    from skillbank.spec import atoms, parse

    signature = world_signature(bundle.manifest.world_id)
    formula = parse(spec, signature)
    fspa = {**bundle.manifest.fspa, "spec": str(formula)}
    fspa["atoms"] = atoms_json(signature, atoms(formula))
    manifest = bundle.manifest.model_copy(update={"spec": spec, "fspa": fspa})
    return dataclasses.replace(bundle, manifest=manifest)


def test_a_spec_over_many_predicates_with_another_automaton_is_refused_untranslated(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    translate = importlib.import_module("skillbank.automata.translate")
    translated: list[Any] = []
    real = translate.translate
    monkeypatch.setattr(translate, "translate", lambda *a: translated.append(a) or real(*a))
    bundle = bundle_factory()
    wrong = bundle.manifest.model_copy(update={"spec": _conjunction(16)})
    before = _counts(app)
    answer = _upload(strict, zip_bytes(dataclasses.replace(bundle, manifest=wrong), tmp_path), auth)
    error = _refused(answer, error_of, "artifact_error", before, app)
    assert "FSPA differs" in error["message"] and error["details"]["differs"] == "its spec or atoms"
    assert translated == []


def test_a_many_predicate_automaton_claiming_its_spec_is_refused_within_the_budget(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
) -> None:
    before = _counts(app)
    for n, code, needle in (
        (10, "artifact_error", "its states or transitions"),  # 1024 states, then compared
        (16, "work_limit_exceeded", "at least 4097 states of one automaton"),
    ):
        bundle = _claiming(bundle_factory(), _conjunction(n))
        start = time.monotonic()
        answer = _upload(strict, zip_bytes(bundle, tmp_path), auth)
        error = _refused(answer, error_of, code, before, app)
        assert needle in error["message"], error
        # the guards of 2**n states are never minimised (that took 37 s for n = 10)
        assert time.monotonic() - start < 30


@pytest.mark.parametrize(
    ("fields", "spec", "resource", "needle"),
    [
        (
            {"work_max_automaton_states": 64},
            _conjunction(7),
            "automaton_states",
            "at least 65 states of one automaton, at most 64",
        ),
        (
            {"work_max_guard_work": 10_000},
            _conjunction(6),
            "guard_work",
            "truth-table bits of one automaton's guards",
        ),
        ({"admission_seconds": 1e-9}, "F b", "seconds", "ran past its deadline of 1e-09 s"),
    ],
)
def test_a_bundle_beyond_the_work_limits_is_422(
    database_url: str,
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    fields: dict[str, Any],
    spec: str,
    resource: str,
    needle: str,
) -> None:
    data = zip_bytes(bundle_factory(spec=spec), tmp_path)
    with _limited_app(database_url, **fields) as app, TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "w")[0]
        auth = {"write": {"Authorization": f"Bearer {secret}"}}
        before = _counts(app)
        error = _refused(_upload(client, data, auth), error_of, "work_limit_exceeded", before, app)
        assert needle in error["message"], error
        assert error["details"]["resource"] == resource
        assert error["details"]["setting"] in error["message"]
        assert error["details"]["setting"].startswith("SKILLBANK_")
    with _limited_app(database_url) as app, TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "w")[0]
        assert (
            _upload(client, data, {"write": {"Authorization": f"Bearer {secret}"}}).status_code
            == 201
        )


def _small_skills(app: FastAPI, factory: Any, tmp_path: Path, count: int) -> list[str]:
    """``count`` registered skills of 4 automaton states each, over predicates of their own."""
    names = []
    for i in range(count):
        spec = f"F (x < {i + 1}) & F (y < {i + 1})"
        _register(app, factory(name=f"s{i}", spec=spec, seed=i), tmp_path)
        names.append(f"s{i}")
    return names


def test_a_product_beyond_the_limit_is_refused_before_it_is_queued(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
) -> None:
    names = _small_skills(app, bundle_factory, tmp_path, 7)
    before = _counts(app)
    formula = " & ".join(names)
    answer = strict.post(f"{V1}/compositions", json={"formula": formula}, headers=auth["write"])
    error = _refused(answer, error_of, "work_limit_exceeded", before, app)
    assert "may have up to 16384 states (4 x 4 x 4 x 4 x 4 x 4 x 4)" in error["message"]
    assert error["details"]["limit"] == 4096
    small = strict.post(f"{V1}/compositions", json={"formula": "s0 & s1"}, headers=auth["write"])
    assert small.status_code == 202, small.text
    assert _finished(strict, small.json()["job"]["id"])["status"] == "succeeded"


def test_a_job_past_its_deadline_fails_with_the_reason(
    database_url: str, bundle_factory: Any, tmp_path: Path
) -> None:
    with _limited_app(database_url, job_seconds=2, workers=1) as app, TestClient(app) as client:
        names = _small_skills(
            app, bundle_factory, tmp_path, 6
        )  # a 4096-state product: minutes of exact work (a 1024-state one can end within 2 s)
        secret = tokens.create_token(app.state.registry.db, ["write"], "w")[0]
        answer = client.post(
            f"{V1}/compositions",
            json={"formula": " & ".join(names)},
            headers={"Authorization": f"Bearer {secret}"},
        )
        assert answer.status_code == 202, answer.text
        start = time.monotonic()
        job = _finished(client, answer.json()["job"]["id"])
        assert job["status"] == "failed"
        assert "WorkLimitError" in job["error"] and "ran past its deadline of 2 s" in job["error"]
        assert "SKILLBANK_JOB_SECONDS" in job["error"]
        assert time.monotonic() - start < 30
        composition = client.get(f"{V1}/compositions/{answer.json()['composition']['id']}").json()
        assert composition["status"] == "failed" and "deadline" in composition["error"]


@pytest.mark.e2e
def test_a_small_job_completes_while_a_heavy_one_runs(
    database_url: str, bundle_factory: Any, tmp_path: Path
) -> None:
    with _limited_app(database_url, job_seconds=20) as app, TestClient(app) as client:
        names = _small_skills(
            app, bundle_factory, tmp_path, 6
        )  # a 4096-state product: minutes of exact work
        secret = tokens.create_token(app.state.registry.db, ["write"], "w")[0]
        headers = {"Authorization": f"Bearer {secret}"}

        def post(formula: str) -> str:
            answer = client.post(f"{V1}/compositions", json={"formula": formula}, headers=headers)
            assert answer.status_code == 202, answer.text
            return str(answer.json()["job"]["id"])

        heavy = post(" & ".join(names))
        deadline = time.monotonic() + 20
        while client.get(f"{V1}/jobs/{heavy}").json()["status"] == "queued":
            assert time.monotonic() < deadline
            time.sleep(0.05)
        small = _finished(client, post("s0"), within_s=20)
        assert small["status"] == "succeeded", small["error"]
        assert client.get(f"{V1}/jobs/{heavy}").json()["status"] == "running"
        assert _finished(client, heavy, within_s=60)["status"] in ("succeeded", "failed")


def _with_file(name: str, data: bytes) -> Callable[[dict[str, bytes]], None]:
    """An edit replacing bundle file ``name`` by ``data``, vouched for by the manifest."""

    def edit(entries: dict[str, bytes]) -> None:
        manifest = json.loads(entries["manifest.json"])
        manifest["files"][name].update(sha256=hashlib.sha256(data).hexdigest(), size=len(data))
        entries["manifest.json"] = json.dumps(manifest).encode()
        entries[name] = data

    return edit


def _changed(bundle: SkillBundle, part: str, value: Any) -> SkillBundle:
    """The bundle with its manifest field, or its critic/actor/replay tensors, replaced."""
    if part in ("critic", "actor", "replay"):
        return dataclasses.replace(bundle, **{part: value})
    return dataclasses.replace(bundle, manifest=bundle.manifest.model_copy(update={part: value}))


_N_Q = 2  # states of the FSPA of "F b", what make_bundle's critic reads


_RECORD = {
    "algorithm": "tabular_q",
    "budget": 10,
    "wall_time_s": 0.5,
    "eval_episodes": 10,
    "eval_success_rate": 1.0,
    "eval_mean_return": 1.0,
}


@pytest.mark.parametrize(
    ("edit", "file", "needle"),
    [
        (_with_file("metrics.json", b"{not json"), "metrics.json", "is not valid JSON"),
        (_with_file("metrics.json", b"\xff\xfe"), "metrics.json", "is not valid JSON"),
        (_with_file("metrics.json", b"[1, 2]"), "metrics.json", "must be a JSON object"),
        (_with_file("metrics.json", b'{"x": NaN}'), "metrics.json", "is not valid JSON"),
        (_with_file("metrics.json", b'{"x": 1e999}'), "metrics.json", "out of the range"),
        (_with_file("metrics.json", rb'{"x": "\udfff"}'), "metrics.json", "lone surrogate"),
        (_with_file("metrics.json", b"[" * 300 + b"]" * 300), "metrics.json", "levels deep"),
    ],
)
def test_a_bundle_with_an_unreadable_metrics_file_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    edit: Callable[[dict[str, bytes]], None],
    file: str,
    needle: str,
) -> None:
    good = zip_bytes(bundle_factory(), tmp_path)
    before = _counts(app)
    error = _refused(
        _upload(strict, rezip(good, edit), auth), error_of, "artifact_error", before, app
    )
    assert file in error["message"] and needle in error["message"], error
    assert _upload(strict, good, auth).status_code == 201


@pytest.mark.parametrize(
    ("part", "value", "file", "needle"),
    [
        ("training_record", {"episodes": 10}, "manifest.json", "malformed training record"),
        ("training_record", {**_RECORD, "budget": "many"}, "manifest.json", "training record"),
        ("training_record", {**_RECORD, "return_curve": [[1]]}, "manifest.json", "training record"),
        ("training_record", {**_RECORD, "metrics": {"x": "y"}}, "manifest.json", "training record"),
        ("config", {"learning_rate": 0.1}, "manifest.json", "unknown training algorithm"),
        ("critic", {"table": np.zeros((80, _N_Q, 4), np.float32)}, "critic.safetensors", "shape"),
        ("critic", {"table": np.zeros((80, _N_Q, 5), np.float64)}, "critic.safetensors", "dtype"),
        ("critic", {"tbl": np.zeros((80, _N_Q, 5), np.float32)}, "critic.safetensors", "missing"),
        (
            "critic",
            {"table": np.full((80, _N_Q, 5), np.inf, np.float32)},
            "critic.safetensors",
            "non-finite",
        ),
    ],
)
def test_a_bundle_the_composer_cannot_read_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    part: str,
    value: Any,
    file: str,
    needle: str,
) -> None:
    bad = _changed(bundle_factory(), part, value)
    before = _counts(app)
    error = _refused(
        _upload(strict, zip_bytes(bad, tmp_path), auth), error_of, "artifact_error", before, app
    )
    assert f"{file}:" in error["message"] and needle in error["message"], error
    assert error["details"]["file"] == file
    assert _upload(strict, zip_bytes(bundle_factory(), tmp_path), auth).status_code == 201


def _actor_with(bundle: SkillBundle, change: Callable[[dict[str, Any]], None]) -> SkillBundle:
    assert bundle.actor is not None
    actor = dict(bundle.actor)
    change(actor)
    return dataclasses.replace(bundle, actor=actor)


def _replay_with(bundle: SkillBundle, **arrays: Any) -> SkillBundle:
    return dataclasses.replace(bundle, replay={**bundle.replay, **arrays})


@pytest.mark.parametrize(
    ("corrupt", "file", "needle"),
    [
        (
            lambda b: _actor_with(b, lambda a: a.update({k: v[:1] for k, v in a.items()})),
            "actor.safetensors",
            "shape",
        ),
        (lambda b: _actor_with(b, lambda a: a.pop(sorted(a)[0])), "actor.safetensors", "missing"),
        (
            lambda b: _replay_with(
                b, obs=np.zeros((16, 3), np.float32), next_obs=np.zeros((16, 3), np.float32)
            ),
            "replay.safetensors",
            "observations of shape [3]",
        ),
        (
            lambda b: _replay_with(
                b, obs=np.zeros((16, 2), np.float32), next_obs=np.zeros((16, 3), np.float32)
            ),
            "replay.safetensors",
            "differ in shape",
        ),
    ],
)
def test_a_bundle_with_unusable_actor_or_replay_tensors_is_422(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: ErrorOf,
    corrupt: Callable[[SkillBundle], SkillBundle],
    file: str,
    needle: str,
) -> None:
    good = bundle_factory(with_actor=True)
    before = _counts(app)
    answer = _upload(strict, zip_bytes(corrupt(good), tmp_path), auth)
    error = _refused(answer, error_of, "artifact_error", before, app)
    assert f"{file}:" in error["message"] and needle in error["message"], error
    assert error["details"]["file"] == file
    assert _upload(strict, zip_bytes(good, tmp_path), auth).status_code == 201


def test_what_is_admitted_composes(
    app: FastAPI,
    strict: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
) -> None:
    for name, spec in (("reach_b", "F b"), ("reach_r", "F r")):
        created = _upload(
            strict,
            zip_bytes(bundle_factory(name=name, spec=spec, with_actor=True), tmp_path),
            auth,
        )
        assert created.status_code == 201, created.text
    answer = strict.post(
        f"{V1}/compositions", json={"formula": "reach_b & reach_r"}, headers=auth["write"]
    )
    assert answer.status_code == 202, answer.text
    job = _finished(strict, answer.json()["job"]["id"])
    assert job["status"] == "succeeded", job["error"]
