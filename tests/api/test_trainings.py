"""Trainings through the REST API: queue, run on the app's worker, register; cancel; refuse."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
import sqlalchemy as sa
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.registry.models import BlobRow, JobRow, VersionRow
from skillbank.registry.training_models import TrainingRow, TrainingRunRow

GRID = "skillbank/GridWorld-v0"
FINAL = ("succeeded", "failed", "cancelled")
#: A tabular Q-learning run of a fraction of a second on the grid.
QUICK = {"n_envs": 256, "eval_episodes": 10}
#: One of about 10 s if nothing stops it (a million updates); its first report comes early.
LONG = {"n_envs": 16, "eval_episodes": 10}


def make_app(database_url: str, workers: int, **settings: Any) -> FastAPI:
    migrate_fresh(database_url)
    return create_app(
        Settings(database_url=database_url, workers=workers, chunk_size=64 * 1024, **settings)
    )


@pytest.fixture
def served(database_url: str) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    """The app with one in-process worker, and a write token's header."""
    app = make_app(database_url, workers=1)
    with TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "trainer")[0]
        yield app, client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


def wait_training(client: TestClient, training_id: str, timeout: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        training: dict[str, Any] = client.get(f"/api/v1/trainings/{training_id}").json()
        if training["status"] in FINAL:
            return training
        time.sleep(0.05)
    raise AssertionError(f"training {training_id} did not finish: {training}")


def counts(app: FastAPI) -> dict[str, int]:
    with app.state.registry.db.session() as s:
        return {
            row.__tablename__: int(
                s.execute(sa.select(sa.func.count()).select_from(row)).scalar_one()
            )
            for row in (TrainingRow, TrainingRunRow, JobRow, VersionRow, BlobRow)
        }


def test_a_training_from_scratch_registers_a_version_whose_lineage_names_the_request(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    app, client, headers = served
    body = {
        "world": "grid",
        "spec": "F b",
        "name": "reach_b",
        "version_label": "first",
        "alias": "candidate",
        "algorithm": "tabular_q",
        "config": QUICK,
        "budget": 4096,
        "seed": 3,
        "validate": {"episodes": 5, "n_envs": 5},
    }
    answer = client.post("/api/v1/trainings", json=body, headers=headers)
    assert answer.status_code == 202, answer.text
    queued = answer.json()
    assert answer.headers["location"].endswith(f"/api/v1/trainings/{queued['id']}")
    assert queued["world_id"] == GRID and queued["budget"] == 4096 and queued["seeds"] == [3]
    assert queued["config"]["n_updates"] == 4096 and queued["config"]["seed"] == 3
    assert queued["request"] == body
    [run] = queued["runs"]
    assert run["job"]["kind"] == "training" and run["seed"] == 3

    done = wait_training(client, queued["id"])
    assert done["status"] == "succeeded", done["error"]
    assert (done["skill"], done["version"], done["error"]) == ("reach_b", 1, None)
    [run] = done["runs"]
    assert run["status"] == "succeeded" and run["attempts"] == 1 and run["node_id"]
    assert 0 < run["steps_done"] <= 4096 and done["steps_done"] == run["steps_done"]
    assert run["latest_success"] is not None and 0.0 <= run["latest_success"] <= 1.0
    assert run["curve"] and run["curve"][-1]["success"] == run["latest_success"]
    assert [p["step"] for p in run["curve"]] == sorted(p["step"] for p in run["curve"])
    assert run["result"]["record"]["algorithm"] == "tabular_q"
    job = client.get(f"/api/v1/jobs/{run['job']['id']}", params={"wait": 10}).json()
    assert (
        job["status"] == "succeeded"
        and job["result"]["version"] == 1
        and job["result"]["training_id"] == done["id"]
    )

    version = app.state.registry.get_version("reach_b", "candidate")
    assert version.version == 1 and version.version_label == "first"
    assert version.lineage is not None
    [figures] = version.lineage.pop("seeds")  # one seed: its figures, no validation to choose
    assert (figures["seed"], figures["node_id"], figures["validation"]) == (3, run["node_id"], None)
    assert version.lineage == {
        "method": "train",
        "training_id": done["id"],
        "request": body,
        "config": done["config"],
        "seed": 3,
        "selected_seed": 3,
    }
    assert version.finetuned_from is None
    validation = client.get(f"/api/v1/validations/{done['validation_id']}").json()
    assert (validation["skill"], validation["version"]) == ("reach_b", 1)
    assert validation["options"]["episodes"] == 5

    listing = client.get("/api/v1/trainings").json()
    assert listing["count"] == 1 and [t["id"] for t in listing["data"]] == [done["id"]]
    again = client.post(f"/api/v1/trainings/{done['id']}/cancel", headers=headers)
    assert again.status_code == 409 and "has succeeded (registered reach_b@1)" in again.text


def test_trainings_are_listed_newest_first_and_paged(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    app, client, headers = served
    app.state.executor.stop()  # nothing runs: the trainings stay queued
    ids = []
    for name in ("one", "two", "three"):
        body = {"world": "grid", "spec": "F b", "name": name, "budget": 10, "validate": False}
        ids.append(client.post("/api/v1/trainings", json=body, headers=headers).json()["id"])
    page = client.get("/api/v1/trainings", params={"offset": 1, "limit": 1}).json()
    assert page["count"] == 3 and [t["id"] for t in page["data"]] == [ids[1]]
    assert [t["name"] for t in client.get("/api/v1/trainings").json()["data"]] == [
        "three",
        "two",
        "one",
    ]


def test_a_queued_training_is_cancelled_and_never_runs(database_url: str) -> None:
    app = make_app(database_url, workers=0)  # no worker: it stays queued
    with TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "trainer")[0]
        headers = {"Authorization": f"Bearer {secret}"}
        body = {"world": "grid", "spec": "F b", "name": "reach_b", "budget": 4096}
        queued = client.post("/api/v1/trainings", json=body, headers=headers).json()
        answer = client.post(f"/api/v1/trainings/{queued['id']}/cancel", headers=headers)
        assert answer.status_code == 202, answer.text
        cancelled = answer.json()
        assert cancelled["status"] == "cancelled" and cancelled["error"] == "cancelled by trainer"
        job_id = cancelled["runs"][0]["job"]["id"]
        assert cancelled["runs"][0]["job"]["status"] == "cancelled"
        again = client.post(f"/api/v1/trainings/{queued['id']}/cancel", headers=headers)
        assert again.status_code == 200 and again.json()["status"] == "cancelled"
        listed = client.get("/api/v1/jobs", params={"status": "cancelled"}).json()["data"]
        assert [j["id"] for j in listed] == [job_id]
        assert client.get(f"/api/v1/jobs/{job_id}", params={"wait": 5}).json()["status"] == (
            "cancelled"
        )

        from skillbank.workers import LocalExecutor

        assert LocalExecutor(app.state.registry).run_once() is None  # nothing to claim
        assert counts(app)["skill_versions"] == 0
        unknown = client.post(
            "/api/v1/trainings/0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b/cancel", headers=headers
        )
        assert unknown.status_code == 404
    app.state.registry.db.dispose()


def test_a_running_training_cancelled_midway_stops_and_stores_nothing(
    served: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    app, client, headers = served
    finished = threading.Event()
    app.state.executor.on_finished(lambda _job_id: finished.set())
    body = {
        "world": "grid",
        "spec": "F b",
        "name": "reach_b",
        "budget": 1_000_000,
        "config": LONG,
    }
    training = client.post("/api/v1/trainings", json=body, headers=headers).json()
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        current = client.get(f"/api/v1/trainings/{training['id']}").json()
        if current["steps_done"] > 0:
            break
        time.sleep(0.02)
    assert current["status"] == "running" and current["steps_done"] > 0
    answer = client.post(f"/api/v1/trainings/{training['id']}/cancel", headers=headers)
    assert answer.status_code == 202, answer.text
    assert finished.wait(60), "the worker did not stop"
    after = client.get(f"/api/v1/trainings/{training['id']}").json()
    [run] = after["runs"]
    assert after["status"] == "cancelled" and run["job"]["status"] == "cancelled"
    assert run["job"]["result"] is None and after["version_id"] is None
    assert 0 < run["steps_done"] < 1_000_000  # stopped mid-way
    assert counts(app)["skill_versions"] == 0
    # its checkpoints are garbage now: `db gc` collects them, and nothing else was stored
    app.state.registry.gc(grace_seconds=0)
    rows = counts(app)
    assert rows["skill_versions"] == 0 and rows["blobs"] == 0


@pytest.fixture
def failed_composition(served: tuple[FastAPI, TestClient, dict[str, str]]) -> str:
    from skillbank.registry.compositions import CompositionStore
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    app = served[0]
    app.state.executor.stop()
    registry = app.state.registry
    import tempfile
    from pathlib import Path

    from skillbank.skills.bundle import save_bundle

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "b.zip"
        skill = train_skill(GRID, "F b", ValueIterationConfig(tol=1e-6, eval_episodes=2))
        save_bundle(to_bundle(skill, "phi2"), path)
        version = registry.register_bundle(path)
    store = CompositionStore(registry)
    composition, _ = store.create_or_get(
        formula="phi2@1", method="max", options={}, version_ids=[version.id]
    )
    store.set_status(composition.id, "failed", "it failed on purpose")
    with registry.db.session(write=True) as s:  # its job as recovery would leave it
        s.execute(sa.update(JobRow).values(status="failed", error="it failed on purpose"))
    return composition.id


def test_bad_input_is_refused_clearly_and_nothing_is_stored(
    served: tuple[FastAPI, TestClient, dict[str, str]], failed_composition: str
) -> None:
    app, client, headers = served
    base = {"world": "grid", "spec": "F b", "name": "reach_b", "budget": 4096}
    cases: list[tuple[dict[str, Any], int, str]] = [
        (
            {"budget": 0},
            422,
            "must lie in 1..1000000, got 0 (setting SKILLBANK_MAX_TRAINING_STEPS)",
        ),
        ({"budget": -5}, 422, "got -5 (setting SKILLBANK_MAX_TRAINING_STEPS)"),
        ({"budget": 1_000_001}, 422, "n_updates of tabular_q) must lie in 1..1000000"),
        ({"budget": None}, 422, "got 4000000 (setting SKILLBANK_MAX_TRAINING_STEPS)"),
        ({"world": "gird"}, 422, "unknown world 'gird'; did you mean 'grid'?"),
        ({"spec": "F (b"}, 422, "unexpected end of input"),
        ({"spec": "F q"}, 422, "unknown predicate for world skillbank/GridWorld-v0: 'q'"),
        (
            {"algorithm": "tabq"},
            422,
            "unknown training algorithm 'tabq'; did you mean 'tabular_q'?",
        ),
        (
            {"config": {"n_update": 5}},
            422,
            "unknown config key 'n_update'; did you mean 'n_updates'",
        ),
        ({"config": {"discount": 2.0}}, 422, "discount must lie in [0, 1)"),
        ({"config": {"n_updates": 10}}, 422, "budget 4096 disagrees with config.n_updates 10"),
        ({"seed": "x"}, 422, "seed"),
        ({"seed": 1.5}, 422, "seed"),
        ({"name": "9lives"}, 422, "name"),
        ({"alias": "latest"}, 422, "alias 'latest' cannot be set"),
        ({"steps": 10}, 422, "steps: Extra inputs are not permitted"),
        ({"validate": {"episodes": 0}}, 422, "episodes"),
        (
            {"from_composition": "0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b"},
            404,
            "no composition '0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b'",
        ),
        (
            {"from_composition": failed_composition},
            422,
            "has failed: it failed on purpose; a training starts only from a composition that "
            "succeeded",
        ),
    ]
    before = counts(app)
    for change, status, says in cases:
        body = {k: v for k, v in {**base, **change}.items() if v is not None}
        answer = client.post("/api/v1/trainings", json=body, headers=headers)
        assert answer.status_code == status, (change, answer.text)
        assert says in answer.json()["error"]["message"], (change, answer.text)
    assert counts(app) == before
    assert before["trainings"] == 0 and before["training_runs"] == 0
    anonymous = client.post("/api/v1/trainings", json=base)
    assert anonymous.status_code == 401


def test_a_training_past_its_deadline_fails_with_the_setting(database_url: str) -> None:
    app = make_app(database_url, workers=1, training_seconds=0.5)
    with TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "trainer")[0]
        body = {"world": "grid", "spec": "F b", "name": "slow", "budget": 1_000_000}
        training = client.post(
            "/api/v1/trainings",
            json={**body, "config": LONG},
            headers={"Authorization": f"Bearer {secret}"},
        ).json()
        done = wait_training(client, training["id"])
        assert done["status"] == "failed"
        assert (
            "ran past its deadline of 0.5 s (setting SKILLBANK_TRAINING_SECONDS)" in (done["error"])
        )
        assert done["runs"][0]["job"]["status"] == "failed"
        assert counts(app)["skill_versions"] == 0
    app.state.registry.db.dispose()


@pytest.fixture(scope="module")
def grid_bundles(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Two exactly solved grid skills (value iteration), as bundle zips."""
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    out = tmp_path_factory.mktemp("grid-bundles")
    paths = {}
    for name, spec in (("phi1", "F r & F g"), ("phi2", "F b")):
        skill = train_skill(GRID, spec, ValueIterationConfig(tol=1e-6, eval_episodes=4))
        paths[name] = out / f"{name}.zip"
        save_bundle(to_bundle(skill, name), paths[name])
    return paths


def test_a_fine_tuning_of_a_composition_registers_a_version_naming_it_and_its_components(
    served: tuple[FastAPI, TestClient, dict[str, str]], grid_bundles: dict[str, Any]
) -> None:
    app, client, headers = served
    registry = app.state.registry
    versions = [registry.register_bundle(grid_bundles[n]) for n in ("phi1", "phi2")]
    composed = client.post(
        "/api/v1/compositions", json={"formula": "phi1 & phi2"}, headers=headers
    ).json()
    cid = composed["composition"]["id"]
    client.get(f"/api/v1/jobs/{composed['job']['id']}", params={"wait": 30})
    assert client.get(f"/api/v1/compositions/{cid}").json()["status"] == "succeeded"

    refused = [
        ({"spec": "F b"}, "trains for its spec '(F r & F g) & (F b)', not 'F b'"),
        ({"world": "plates"}, "is over world skillbank/GridWorld-v0, not skillbank/Plates-v0"),
        ({"algorithm": "dqn"}, "fine-tuning trains tabular_q or sac, not 'dqn'"),
    ]
    for change, says in refused:
        body = {"from_composition": cid, "name": "both", "budget": 20_000, **change}
        answer = client.post("/api/v1/trainings", json=body, headers=headers)
        assert answer.status_code == 422 and says in answer.json()["error"]["message"], answer.text
    assert counts(app)["trainings"] == 0

    body = {
        "from_composition": cid,
        "name": "both",
        "budget": 20_000,
        "config": QUICK,
        "validate": False,
    }
    answer = client.post("/api/v1/trainings", json=body, headers=headers)
    assert answer.status_code == 202, answer.text
    queued = answer.json()
    assert queued["from_composition_id"] == cid and queued["world_id"] == GRID
    assert queued["spec"] == "(F r & F g) & (F b)" and queued["algorithm"] == "tabular_q"
    done = wait_training(client, queued["id"])
    assert done["status"] == "succeeded", done["error"]
    assert done["validation_id"] is None
    [run] = done["runs"]
    report = run["result"]["report"]
    assert report["spec"] == done["spec"] and report["warm_exact_success_probability"] > 0.9
    assert run["latest_success"] is not None and run["steps_done"] > 0

    version = registry.get_version("both", 1)
    assert version.spec == "(F r & F g) & (F b)" and version.finetuned_from == cid
    lineage = dict(version.lineage or {})
    assert lineage["method"] == "fine_tune" and lineage["training_id"] == done["id"]
    assert (lineage["composition"], lineage["formula"]) == (cid, "phi1@1 & phi2@1")
    assert lineage["composition_method"] == "max" and lineage["request"] == body
    assert lineage["budget"] == 20_000 and lineage["report"] == report
    assert lineage["components"] == [
        {
            "name": v.name,
            "version": v.version,
            "fingerprint": v.fingerprint,
            "bundle_sha256": v.bundle_sha256,
        }
        for v in versions
    ]
