"""An app on a fresh database holding given grid bundles, with a write token: what the tests of
composition by specification (Boolean and temporal) serve from."""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.skills.bundle import SkillBundle, save_bundle

GRID = "skillbank/GridWorld-v0"
V1 = "/api/v1"


def exact_bundles(specs: Mapping[str, str]) -> dict[str, SkillBundle]:
    """Grid-world skills solved exactly (value iteration, tabular critics), by name."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(discount=0.95, tol=1e-6, eval_episodes=4)
    return {n: to_bundle(train_skill(GRID, spec, config), n) for n, spec in specs.items()}


def serve_bundles(
    database_url: str, bundles: Mapping[str, SkillBundle], tmp_path: Path
) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    """(app, client, write headers) with ``bundles`` registered; disposed afterwards."""
    migrate_fresh(database_url)
    settings = Settings(database_url=database_url, workers=1, chunk_size=64 * 1024)
    app = create_app(settings)
    with TestClient(app) as client:
        registry = app.state.registry
        for name, bundle in bundles.items():
            save_bundle(bundle, tmp_path / f"{name}.zip")
            registry.register_bundle(tmp_path / f"{name}.zip")
        secret = tokens.create_token(registry.db, ["write"], "composer")[0]
        yield app, client, {"Authorization": f"Bearer {secret}"}
    app.state.registry.db.dispose()


def wait_job(client: TestClient, job_id: str, timeout: float = 120.0) -> dict[str, Any]:
    """Poll the job until it has succeeded or failed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job: dict[str, Any] = client.get(f"{V1}/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed"):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish: {job}")
