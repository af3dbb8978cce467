"""The validations API: a composition's and a skill's policy validated by a job; refusals."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.skills.bundle import save_bundle

GRID = "skillbank/GridWorld-v0"


@pytest.fixture(scope="module")
def bundle_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Exactly solved grid-world skills phi1 = F r & F g and phi2 = F b, as zips."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    out = tmp_path_factory.mktemp("bundles")
    config = ValueIterationConfig(tol=1e-6, eval_episodes=4)
    files = {}
    for name, spec in (("phi1", "F r & F g"), ("phi2", "F b")):
        files[name] = out / f"{name}.zip"
        save_bundle(to_bundle(train_skill(GRID, spec, config), name), files[name])
    return files


@pytest.fixture
def served(tmp_path: Path, bundle_files: dict[str, Path]) -> Iterator[tuple[TestClient, dict]]:
    """An app on SQLite with phi1 and phi2 registered, one worker, and a write token."""
    app: FastAPI = create_app(
        Settings(database_url=f"sqlite:///{tmp_path / 'v.db'}", workers=1, chunk_size=64 * 1024)
    )
    for path in bundle_files.values():
        app.state.registry.register_bundle(path)
    secret = tokens.create_token(app.state.registry.db, ["write"])[0]
    with TestClient(app) as client:
        yield client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


def wait(client: TestClient, url: str, timeout: float = 90.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body: dict[str, Any] = client.get(url).json()
        if body["status"] in ("succeeded", "failed"):
            return body
        time.sleep(0.05)
    raise AssertionError(f"{url} did not finish")


def test_a_composition_is_validated_and_its_results_are_shown(
    served: tuple[TestClient, dict[str, str]],
) -> None:
    client, headers = served
    posted = client.post(
        "/api/v1/compositions",
        json={"formula": "phi1 & phi2", "validate": {"episodes": 16, "threshold": 0.5}},
        headers=headers,
    ).json()
    cid = posted["composition"]["id"]
    job = wait(client, f"/api/v1/jobs/{posted['job']['id']}")
    assert job["status"] == "succeeded"
    validation_id = job["result"]["validation_id"]
    validation = wait(client, f"/api/v1/validations/{validation_id}")
    assert validation["status"] == "succeeded", validation["error"]
    report = validation["report"]
    assert report["episodes"] == 16 and 0 <= report["ci_low"] <= report["success_rate"]
    assert report["success_rate"] <= report["ci_high"] <= 1
    assert report["success_rate"] > 0.9  # the exact solution composes well on the grid
    assert validation["passed"] is True and validation["composition_id"] == cid
    shown = client.get(f"/api/v1/compositions/{cid}").json()["validations"]
    assert [v["id"] for v in shown] == [validation_id]

    again = client.post(
        "/api/v1/validations",
        json={"composition_id": cid, "episodes": 8, "seed": 3, "threshold": 1.0},
        headers=headers,
    )
    assert again.status_code == 202, again.text
    second = wait(client, f"/api/v1/validations/{again.json()['id']}")
    assert second["report"]["episodes"] == 8
    assert second["passed"] is (second["report"]["ci_low"] >= 1.0)  # False: ci_low < 1 at n=8
    inline = [v["id"] for v in client.get(f"/api/v1/compositions/{cid}").json()["validations"]]
    assert inline == [validation_id, second["id"]]  # the composition's read: oldest first
    listed = client.get(f"/api/v1/compositions/{cid}/validations").json()
    assert ([v["id"] for v in listed["data"]], listed["count"]) == (inline[::-1], 2)
    paged = client.get(f"/api/v1/compositions/{cid}/validations", params={"offset": 1}).json()
    assert [v["id"] for v in paged["data"]] == [validation_id]


def test_a_skill_version_is_validated(served: tuple[TestClient, dict[str, str]]) -> None:
    client, headers = served
    answer = client.post(
        "/api/v1/validations", json={"skill": "phi2", "episodes": 8}, headers=headers
    )
    assert answer.status_code == 202, answer.text
    assert (answer.json()["skill"], answer.json()["version"]) == ("phi2", 1)
    done = wait(client, f"/api/v1/validations/{answer.json()['id']}")
    assert done["status"] == "succeeded", done["error"]
    assert done["report"]["successes"] == 8 and done["passed"] is None
    listed = client.get("/api/v1/skills/phi2/versions/1/validations").json()
    assert (listed["count"], listed["data"][0]["id"]) == (1, done["id"])
    assert listed["data"][0]["report"] == done["report"]


@pytest.mark.parametrize(
    ("body", "status"),
    [
        ({"episodes": 8}, 422),  # no target
        ({"skill": "phi2", "composition_id": "0" * 8 + "-0000-0000-0000-" + "0" * 12}, 422),
        ({"skill": "phi2", "episodes": 0}, 422),
        ({"skill": "phi2", "threshold": 1.5}, 422),
        ({"skill": "phi3"}, 404),
        ({"skill": "phi2", "version": "7"}, 404),
        ({"composition_id": "0" * 8 + "-0000-0000-0000-" + "0" * 12}, 404),
    ],
)
def test_bad_validation_requests_are_refused(
    served: tuple[TestClient, dict[str, str]],
    body: dict[str, Any],
    status: int,
    error_of: Callable[[Any], dict[str, Any]],
) -> None:
    client, headers = served
    answer = client.post("/api/v1/validations", json=body, headers=headers)
    assert answer.status_code == status, answer.text
    error_of(answer)
    # nothing queued by the refusal (the registrations queued their skills' own figures)
    assert {j["kind"] for j in client.get("/api/v1/jobs").json()["data"]} <= {"skill_exact"}
