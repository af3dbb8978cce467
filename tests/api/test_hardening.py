"""Hostile input through HTTP: a 4xx with the error shape, and nothing stored, never a 500.

Each test runs on SQLite and on PostgreSQL. "Nothing stored" is checked on the tables an
accepted request would have written: skills, versions, blobs, compositions and jobs. Bodies
that must not be read are checked by driving the ASGI app directly and counting what it pulls;
``tests/attack`` repeats the attacks against a real ``skillbank serve``.
"""

from __future__ import annotations

import asyncio
import json
import shutil
import stat
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hostile import counts, deep_header, deep_manifest, rezip, with_modes, zip_bytes

from skillbank.bounds import MAX_DB_INT, MAX_NESTING_DEPTH
from skillbank.errors import InvalidRequestError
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
    record = {"deep": deep}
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
    from skillbank.registry import Database, migrate
    from skillbank.registry.scratch import default_temp_dir

    db = Database(database_url)
    migrate.upgrade(db)
    db.dispose()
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
    real = registry.register_bundle

    def watching(path: Path, *args: Any) -> Any:
        seen.append((path, path.stat().st_size, registry.scratch.clean().files_removed))
        return real(path, *args)

    monkeypatch.setattr(registry, "register_bundle", watching)
    data = zip_bytes(bundle_factory(), tmp_path)
    assert _upload(strict, data, auth).status_code == 201
    [(path, size, cleaned)] = seen
    assert path.parent == registry.scratch.path and size == len(data)
    assert cleaned == 0  # a cleaner running meanwhile leaves it alone
    assert list(registry.scratch.path.iterdir()) == []  # and it is gone afterwards
    refused = _upload(strict, b"not a zip", auth)
    assert refused.status_code == 422 and list(registry.scratch.path.iterdir()) == []
