"""The compositions API end to end: queue, run on the local executor, download, refuse."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry.jobs import JobStore
from skillbank.runtime import load_policy
from skillbank.skills.bundle import SkillBundle, save_bundle
from skillbank.workers import ProcessIdentity

GRID = "skillbank/GridWorld-v0"


def grid_bundle(name: str, spec: str, discount: float = 0.95, label: str = "") -> SkillBundle:
    """An exactly solved grid-world skill (value iteration, tabular critic)."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(discount=discount, tol=1e-6, eval_episodes=4)
    bundle: SkillBundle = to_bundle(train_skill(GRID, spec, config), name, label)
    return bundle


@pytest.fixture(scope="module")
def bundles() -> dict[str, SkillBundle]:
    return {
        "phi1": grid_bundle("phi1", "F r & F g"),
        "phi2": grid_bundle("phi2", "F b"),
        # another bundle of phi2 (the same bundle again is not a new version)
        "phi2_v2": grid_bundle("phi2", "F b", label="v2"),
        "far": grid_bundle("far", "F b", discount=0.9),
    }


def make_app(database_url: str, workers: int) -> FastAPI:
    migrate_fresh(database_url)
    return create_app(Settings(database_url=database_url, workers=workers, chunk_size=64 * 1024))


@pytest.fixture
def served(database_url: str) -> Iterator[tuple[FastAPI, TestClient]]:
    """The app with one in-process worker (started by the app's lifespan)."""
    app = make_app(database_url, workers=1)
    with TestClient(app) as client:
        yield app, client
    app.state.registry.db.dispose()


@pytest.fixture
def headers(served: tuple[FastAPI, TestClient]) -> dict[str, str]:
    from skillbank.registry import tokens

    secret = tokens.create_token(served[0].state.registry.db, ["write"], "composer")[0]
    return {"Authorization": f"Bearer {secret}"}


@pytest.fixture
def register(
    served: tuple[FastAPI, TestClient], bundles: dict[str, SkillBundle], tmp_path: Path
) -> Callable[[str], Any]:
    def _register(key: str) -> Any:
        path = tmp_path / f"{key}-{time.monotonic_ns()}.zip"
        save_bundle(bundles[key], path)
        return served[0].state.registry.register_bundle(path)

    return _register


def wait_job(client: TestClient, job_id: str, timeout: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job: dict[str, Any] = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed"):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish: {job}")


def compose(client: TestClient, headers: dict[str, str], formula: str, **body: Any) -> Any:
    return client.post("/api/v1/compositions", json={"formula": formula, **body}, headers=headers)


def test_composition_runs_and_its_policy_downloads_and_runs(
    served: tuple[FastAPI, TestClient], headers: dict[str, str], register: Callable[[str], Any]
) -> None:
    app, client = served
    register("phi1"), register("phi2")
    answer = compose(client, headers, "phi1 & phi2", method="max")
    assert answer.status_code == 202, answer.text
    body = answer.json()
    assert body["queued"] is True and body["job"]["kind"] == "composition"
    cid = body["composition"]["id"]
    assert answer.headers["location"].endswith(f"/compositions/{cid}")
    assert body["composition"]["status"] in ("queued", "running", "succeeded")
    job = wait_job(client, body["job"]["id"])
    assert job["status"] == "succeeded", job["error"]
    assert job["progress"] == 1.0 and job["result"]["composition_id"] == cid

    comp = client.get(f"/api/v1/compositions/{cid}").json()
    assert comp["status"] == "succeeded" and comp["error"] is None
    assert comp["formula"] == "phi1@1 & phi2@1"
    assert [(o["skill"], o["version"]) for o in comp["operands"]] == [("phi1", 1), ("phi2", 1)]
    assert comp["product"]["n_states"] == 8 and comp["product"]["n_components"] == 2
    assert comp["record"]["extraction"] == {"kind": "greedy"}
    assert comp["record"]["exact"]["composed"]["success"] > 0.95

    download = client.get(f"/api/v1/compositions/{cid}/policy")
    assert download.status_code == 200
    assert download.headers["etag"] == f'"{comp["policy"]["sha256"]}"'
    assert (
        client.get(
            f"/api/v1/compositions/{cid}/policy",
            headers={"If-None-Match": download.headers["etag"]},
        ).status_code
        == 304
    )
    url = f"/api/v1/compositions/{cid}/policy"
    for header in ("*", f"W/{download.headers['etag']}", f'"other", {download.headers["etag"]}'):
        assert client.get(url, headers={"If-None-Match": header}).status_code == 304
    assert client.get(url, headers={"If-None-Match": '"other"'}).status_code == 200
    head = client.head(url)
    assert head.status_code == 200 and head.content == b""
    assert head.headers["etag"] == download.headers["etag"]
    assert head.headers["content-length"] == str(len(download.content))
    policy = load_policy(download.content)
    obs = np.array([[0.0, 0.0]])
    policy.reset(obs)
    assert policy.act(obs).shape == (1,)

    fspa = client.get(f"/api/v1/compositions/{cid}/fspa").json()
    assert fspa["acceptance"] == "0 & 1" and len(fspa["components"]) == 2
    dot = client.get(f"/api/v1/compositions/{cid}/fspa", params={"format": "dot"})
    assert dot.status_code == 200 and dot.text.lstrip().startswith("digraph")

    # the same composition, spelt differently, is not computed again
    again = compose(client, headers, "phi1@1 & phi2@latest", method="max")
    assert again.status_code == 200, again.text
    assert again.json()["queued"] is False and again.json()["composition"]["id"] == cid
    other = compose(client, headers, "phi1 & phi2", method="average")
    assert other.status_code == 202 and other.json()["composition"]["id"] != cid

    # a composed version cannot be archived, and gc keeps the policy
    deleted = client.delete("/api/v1/skills/phi1/versions/1", headers=headers)
    assert deleted.status_code == 409
    app.state.registry.gc(grace_seconds=0)
    assert client.get(f"/api/v1/compositions/{cid}/policy").content == download.content


def test_refusals_come_before_anything_is_queued(
    served: tuple[FastAPI, TestClient],
    headers: dict[str, str],
    register: Callable[[str], Any],
    error_of: Callable[[Any], dict[str, Any]],
) -> None:
    app, client = served
    register("phi1"), register("phi2"), register("far"), register("phi2_v2")
    app.state.registry.archive_version("phi2", 1)

    malformed = compose(client, headers, "phi1 & (phi2")
    assert malformed.status_code == 422
    assert error_of(malformed)["code"] == "query_syntax_error"
    assert error_of(malformed)["details"]["column"] == len("phi1 & (phi2") + 1

    unknown = compose(client, headers, "phi1 & phi3")
    assert unknown.status_code == 404
    assert "phi1" in error_of(unknown)["details"]["close_matches"]

    incompatible = compose(client, headers, "phi2 | far")
    assert incompatible.status_code == 422
    error = error_of(incompatible)
    assert error["code"] == "incompatible_skills" and "discount" in error["message"]
    assert error["details"]["skills"] == ["phi2@2", "far@1"]
    assert error["details"]["field"] == "discount"
    assert "accept_mismatched_rewards" in error["message"]

    archived = compose(client, headers, "phi1 & phi2@1")
    assert archived.status_code == 409
    assert "archived" in error_of(archived)["message"]

    twelve = compose(client, headers, " & ".join(f"s{i}" for i in range(12)))
    assert twelve.status_code == 422
    assert "at most 10 distinct skills" in error_of(twelve)["message"]

    bad_option = compose(client, headers, "phi1", options={"alpha": -1.0})
    assert bad_option.status_code == 422
    bad_validate = compose(client, headers, "phi1", validate={"episodes": "many"})
    assert bad_validate.status_code == 422

    extraction = compose(client, headers, "phi1", extraction="telepathy")
    assert extraction.status_code == 422
    assert "'gpi'" in error_of(extraction)["message"]
    assert "'actor'" in error_of(extraction)["message"]
    for bad in ({"gpi_samples": 0}, {"gpi_iterations": -1}, {"extraction": 3}):
        assert compose(client, headers, "phi1", options=bad).status_code == 422
    disagree = compose(client, headers, "phi1", extraction="gpi", options={"extraction": "actor"})
    assert disagree.status_code == 422

    assert compose(client, {}, "phi1").status_code == 401
    # the registrations queued their skills' own exact figures; the refusals queued nothing
    jobs = client.get("/api/v1/jobs").json()["data"]
    assert {j["kind"] for j in jobs} <= {"skill_exact"}


def test_a_failing_composition_reports_why_and_can_be_retried(
    served: tuple[FastAPI, TestClient],
    headers: dict[str, str],
    register: Callable[[str], Any],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import skillbank.workers.composition_job as composition_job

    def broken(*_args: Any, **_kwargs: Any) -> Any:
        raise RuntimeError("extraction diverged")

    _, client = served
    register("phi1")
    monkeypatch.setattr(composition_job, "compose", broken)
    first = compose(client, headers, "phi1").json()
    job = wait_job(client, first["job"]["id"])
    assert (job["status"], job["error"]) == ("failed", "RuntimeError: extraction diverged")
    comp = client.get(f"/api/v1/compositions/{first['composition']['id']}").json()
    assert comp["status"] == "failed" and comp["error"] == "RuntimeError: extraction diverged"
    assert client.get(f"/api/v1/compositions/{comp['id']}/policy").status_code == 409
    validation = {"composition_id": comp["id"], "episodes": 4}
    assert client.post("/api/v1/validations", json=validation, headers=headers).status_code == 409

    monkeypatch.undo()
    retry = compose(client, headers, "phi1")
    assert retry.status_code == 202 and retry.json()["composition"]["id"] == comp["id"]
    assert wait_job(client, retry.json()["job"]["id"])["status"] == "succeeded"
    assert client.get(f"/api/v1/compositions/{comp['id']}").json()["status"] == "succeeded"


def test_a_restarted_server_fails_the_composition_its_worker_was_running(
    database_url: str, bundles: dict[str, SkillBundle], tmp_path: Path
) -> None:
    from skillbank.registry import tokens

    app = make_app(database_url, workers=0)  # nothing runs the job
    with TestClient(app) as client:
        save_bundle(bundles["phi2"], tmp_path / "phi2.zip")
        app.state.registry.register_bundle(tmp_path / "phi2.zip")
        secret = tokens.create_token(app.state.registry.db, ["write"])[0]
        body = compose(client, {"Authorization": f"Bearer {secret}"}, "phi2").json()
    # a worker of an earlier process on this host (same pid, another token) took the job
    earlier = ProcessIdentity(token="00000001")
    claimed = JobStore(app.state.registry.db).claim(earlier.worker_id("local", 0), ["composition"])
    assert claimed is not None and claimed.id == body["job"]["id"]
    app.state.registry.db.dispose()

    restarted = make_app(database_url, workers=1)
    with TestClient(restarted) as client:
        comp = client.get(f"/api/v1/compositions/{body['composition']['id']}").json()
    restarted.state.registry.db.dispose()
    assert comp["status"] == "failed"
    assert comp["error"].startswith("worker lost:") and "earlier process" in comp["error"]
    assert comp["job"]["status"] == "failed"


def test_mismatched_rewards_compose_only_when_accepted_and_the_record_says_so(
    served: tuple[FastAPI, TestClient], headers: dict[str, str], register: Callable[[str], Any]
) -> None:
    _, client = served
    register("phi2"), register("far")
    assert compose(client, headers, "phi2 | far").status_code == 422
    answer = compose(
        client, headers, "phi2 | far", options={"accept_mismatched_rewards": True, "exact": False}
    )
    assert answer.status_code == 202, answer.text
    job = wait_job(client, answer.json()["job"]["id"])
    assert job["status"] == "succeeded", job["error"]
    comp = client.get(f"/api/v1/compositions/{answer.json()['composition']['id']}").json()
    assert comp["options"]["accept_mismatched_rewards"] is True
    assert comp["record"]["mismatched_rewards"] == [
        {"field": "discount", "skills": ["phi2@1", "far@1"], "values": [0.95, 0.9]}
    ]


def test_listing_compositions_costs_the_same_queries_for_any_page_size(
    database_url: str, bundles: dict[str, SkillBundle], tmp_path: Path
) -> None:
    """GET /compositions loads related rows in batches: no query per composition (N+1)."""
    import sqlalchemy as sa

    from skillbank.registry import tokens

    app = make_app(database_url, workers=0)  # queued, never run: only the listing is measured
    try:
        registry = app.state.registry
        for key in ("phi1", "phi2"):
            save_bundle(bundles[key], tmp_path / f"{key}.zip")
            registry.register_bundle(tmp_path / f"{key}.zip")
        secret = tokens.create_token(registry.db, ["write"], "lister")[0]
        headers = {"Authorization": f"Bearer {secret}"}
        statements: list[str] = []

        def count(conn: Any, cursor: Any, statement: str, *args: Any) -> None:
            statements.append(statement)

        with TestClient(app) as client:

            def listing_queries() -> tuple[int, int]:
                statements.clear()
                sa.event.listen(registry.db.engine, "before_cursor_execute", count)
                try:
                    page = client.get("/api/v1/compositions?limit=200", headers=headers).json()
                finally:
                    sa.event.remove(registry.db.engine, "before_cursor_execute", count)
                return len(page["data"]), len(statements)

            made = 0
            seen = []
            for target in (2, 12):
                while made < target:
                    answer = compose(
                        client, headers, "phi1 & phi2", method="soft", options={"alpha": 1 + made}
                    )
                    assert answer.status_code == 202, answer.text
                    made += 1
                seen.append(listing_queries())
        (small, small_queries), (large, large_queries) = seen
        assert (small, large) == (2, 12)
        assert large_queries == small_queries, (small_queries, large_queries)
        assert large_queries <= 10
    finally:
        app.state.registry.db.dispose()
