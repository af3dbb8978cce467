"""Trainings of several seeds through the REST API: one job per seed, the best by a validation
registered with every seed's figures in its lineage; a cancel stops every seed; a seed that
fails stops the others; bad seeds are refused."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.registry import tokens
from skillbank.registry.checkpoints import CheckpointStore
from skillbank.workers import LocalExecutor
from tests.api.test_trainings import counts, make_app, wait_training

#: Small enough that seeds differ in what they reach (about a second each).
BODY = {
    "world": "grid",
    "spec": "F r & F g",
    "name": "reach_rg",
    "config": {"n_envs": 64, "eval_episodes": 20},
    "budget": 6000,
    "seeds": [0, 1, 2],
    "validate": {"episodes": 40, "seed": 1000, "n_envs": 8},
}


@pytest.fixture
def idle(database_url: str) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    """The app with no worker of its own (jobs run when a test runs them), and a write token."""
    app = make_app(database_url, workers=0)
    with TestClient(app) as client:
        secret = tokens.create_token(app.state.registry.db, ["write"], "trainer")[0]
        yield app, client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


def test_the_best_seed_by_validation_is_registered_with_every_seed_s_figures(
    idle: tuple[FastAPI, TestClient, dict[str, str]],
) -> None:
    app, client, headers = idle
    answer = client.post("/api/v1/trainings", json=BODY, headers=headers)
    assert answer.status_code == 202, answer.text
    queued = answer.json()
    assert queued["seeds"] == [0, 1, 2] and queued["config"]["seed"] == 0
    assert [r["seed"] for r in queued["runs"]] == [0, 1, 2]
    assert len({r["job"]["id"] for r in queued["runs"]}) == 3
    registry = app.state.registry
    # three seeds, then the version's validation and its own exact figures (skill_exact)
    assert LocalExecutor(registry).drain() == 5
    done = wait_training(client, queued["id"])
    assert done["status"] == "succeeded", done["error"]
    runs = done["runs"]
    assert all(r["node_id"] == f"local:{socket.gethostname()}" for r in runs)
    selections = [r["result"]["selection"] for r in runs]
    # every candidate validated on the same episodes
    assert all(s["options"] == selections[0]["options"] for s in selections)
    assert selections[0]["options"]["episodes"] == 40 and selections[0]["options"]["seed"] == 1000
    key = [
        (s["success_rate"], r["result"]["record"]["eval_success_rate"], -r["seed"])
        for s, r in zip(selections, runs, strict=True)
    ]
    best = runs[key.index(max(key))]
    assert [r["seed"] for r in runs if r["result"].get("selected")] == [best["seed"]]
    version = registry.get_version("reach_rg", done["version"])
    assert version.lineage is not None and version.lineage["selected_seed"] == best["seed"]
    assert version.lineage["seed"] == best["seed"]
    figures = {f["seed"]: f for f in version.lineage["seeds"]}
    assert sorted(figures) == [0, 1, 2]
    for run, selection in zip(runs, selections, strict=True):
        assert figures[run["seed"]]["validation"]["successes"] == selection["successes"]
        assert figures[run["seed"]]["node_id"] == run["node_id"]
    # the version's own validation (same options) finds what the choice found
    validation = client.get(f"/api/v1/validations/{done['validation_id']}").json()
    chosen = best["result"]["selection"]
    assert validation["report"]["successes"] == chosen["successes"]
    assert validation["report"]["episodes"] == chosen["episodes"] == 40
    assert CheckpointStore(registry.blobs).of_training(done["id"]) == ()
    assert counts(app)["skill_versions"] == 1


def test_a_cancel_stops_every_seed(idle: tuple[FastAPI, TestClient, dict[str, str]]) -> None:
    app, client, headers = idle
    queued = client.post("/api/v1/trainings", json=BODY, headers=headers).json()
    first = LocalExecutor(app.state.registry).run_once()  # one seed trains, the others wait
    assert first is not None and first.status == "succeeded"
    answer = client.post(f"/api/v1/trainings/{queued['id']}/cancel", headers=headers)
    assert answer.status_code == 202, answer.text
    cancelled = answer.json()
    statuses = sorted(r["job"]["status"] for r in cancelled["runs"])
    assert statuses == ["cancelled", "cancelled", "succeeded"]
    assert LocalExecutor(app.state.registry).run_once() is None
    assert counts(app)["skill_versions"] == 0


def test_a_seed_that_fails_stops_the_others(
    idle: tuple[FastAPI, TestClient, dict[str, str]], monkeypatch: pytest.MonkeyPatch
) -> None:
    from skillbank.errors import WorldError
    from skillbank.workers import training_job

    app, client, headers = idle
    queued = client.post("/api/v1/trainings", json=BODY, headers=headers).json()

    def refuse(*_args: Any, **_kwargs: Any) -> Any:
        raise WorldError("no such luck")

    monkeypatch.setattr(training_job, "train_skill", refuse)
    failed = LocalExecutor(app.state.registry).run_once()
    assert failed is not None and failed.status == "failed"
    after = client.get(f"/api/v1/trainings/{queued['id']}").json()
    assert after["status"] == "failed" and after["error"] == "WorldError: no such luck"
    assert sorted(r["job"]["status"] for r in after["runs"]) == ["cancelled", "cancelled", "failed"]
    assert LocalExecutor(app.state.registry).run_once() is None


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"seeds": [1, 1]}, "seeds"),
        ({"seeds": [0], "seed": 0}, "seeds"),
        ({"seeds": []}, "seeds"),
        ({"seeds": [-1]}, "seeds"),
        ({"seeds": list(range(65))}, "seeds"),
    ],
)
def test_bad_seeds_are_refused(
    idle: tuple[FastAPI, TestClient, dict[str, str]], change: dict[str, Any], field: str
) -> None:
    app, client, headers = idle
    answer = client.post("/api/v1/trainings", json={**BODY, **change}, headers=headers)
    assert answer.status_code == 422, answer.text
    assert field in answer.text
    assert counts(app)["trainings"] == 0
