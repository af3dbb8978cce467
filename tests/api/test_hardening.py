"""Hostile input through HTTP: a 422 with the error shape, and nothing stored, never a 500.

Each test runs on SQLite and on PostgreSQL. "Nothing stored" is checked on the tables an
accepted request would have written: skills, versions, blobs, compositions and jobs.
"""

from __future__ import annotations

import hashlib
import io
import json
import stat
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.bounds import MAX_DB_INT, MAX_NESTING_DEPTH
from skillbank.errors import InvalidRequestError
from skillbank.registry.models import Blob, Composition, Job, Skill, SkillVersion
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
    with app.state.registry.db.session() as s:
        return {
            model.__tablename__: int(s.scalar(sa.select(sa.func.count()).select_from(model)) or 0)
            for model in (Skill, SkillVersion, Blob, Composition, Job)
        }


def _register(app: FastAPI, bundle: SkillBundle, tmp_path: Path) -> None:
    path = tmp_path / f"{bundle.manifest.name}-{time.monotonic_ns()}.zip"
    save_bundle(bundle, path)
    app.state.registry.register_bundle(path)


def _upload(client: TestClient, data: bytes, auth: dict[str, dict[str, str]]) -> Any:
    return client.post(f"{V1}/skills", files={"bundle": ("b.zip", data)}, headers=auth["write"])


def _zip_bytes(bundle: SkillBundle, tmp_path: Path) -> bytes:
    path = tmp_path / f"upload-{time.monotonic_ns()}.zip"
    save_bundle(bundle, path)
    return path.read_bytes()


def _rezip(data: bytes, edit: Callable[[dict[str, bytes]], None]) -> bytes:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    edit(entries)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for name, content in entries.items():
            zf.writestr(name, content)
    return out.getvalue()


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
    answer = _upload(strict, _zip_bytes(deep, tmp_path), auth)
    error = _refused(answer, error_of, "spec_syntax_error", before, app)
    assert f"nested more than {MAX_NESTING_DEPTH} levels" in error["message"]


def _deep_manifest(entries: dict[str, bytes]) -> None:
    text = entries["manifest.json"].decode().rstrip().rstrip("}")
    entries["manifest.json"] = (text + ', "x": ' + "[" * 5000 + "]" * 5000 + "}").encode()


def _deep_header(entries: dict[str, bytes]) -> None:
    """A critic whose header nests deeply, vouched for by the manifest (so that it is read)."""
    header = ('{"__metadata__": {"x": ' + "[" * 5000 + "]" * 5000 + "}}").encode()
    critic = len(header).to_bytes(8, "little") + header
    manifest = json.loads(entries["manifest.json"])
    manifest["files"]["critic.safetensors"].update(
        sha256=hashlib.sha256(critic).hexdigest(), size=len(critic)
    )
    entries["manifest.json"] = json.dumps(manifest).encode()
    entries["critic.safetensors"] = critic


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (_deep_manifest, "manifest.json nests 5000 levels deep"),
        (_deep_header, "header of critic.safetensors nests 5001 levels deep"),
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
    data = _rezip(_zip_bytes(bundle_factory(), tmp_path), edit)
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
    created = _upload(strict, _zip_bytes(nested, tmp_path), auth)
    assert created.status_code == 201, created.text
    again = strict.get(f"{V1}/skills/reach_b/versions/1")
    assert again.status_code == 200 and again.json()["training_record"] == record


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


def _with_modes(data: bytes, modes: dict[str, int], extra: dict[str, bytes]) -> bytes:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        entries = {i.filename: zf.read(i) for i in zf.infolist()}
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for name, content in {**entries, **extra}.items():
            info = zipfile.ZipInfo(name)
            info.create_system = 3
            info.external_attr = modes.get(name, stat.S_IFREG | 0o644) << 16
            zf.writestr(info, content)
    return out.getvalue()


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
    data = _zip_bytes(bundle_factory(), tmp_path)
    before = _counts(app)
    answer = _upload(strict, _with_modes(data, modes, extra), auth)
    error = _refused(answer, error_of, "artifact_error", before, app)
    assert needle in error["message"]
    assert _upload(strict, _with_modes(data, {}, {}), auth).status_code == 201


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
