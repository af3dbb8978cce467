"""The grid demo's registry for the UI tests: its skills, and what the demo does with them.

``populate`` registers the demo's ``phi1 = F r & F g`` and ``phi2 = F b``
(:data:`skillbank.demo.grid.GRID`), composes ``phi1 & phi2`` (validated) and validates
``phi1``, all through the API, as ``make demo`` leaves its registry.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
from fastapi.testclient import TestClient

from skillbank.config import Settings

GRID = "skillbank/GridWorld-v0"
EPISODES = 20


#: The grid demo's case-study skills the UI registry holds (the demo also trains primitives).
UI_SKILLS = ("phi1", "phi2")


def demo_specs() -> dict[str, str]:
    """The grid demo's case-study skills: name -> spec."""
    from skillbank.demo.grid import GRID as CASE

    return {name: CASE.skills[name][0] for name in UI_SKILLS}  # type: ignore[index]


@dataclass
class Populated:
    """What :func:`populate` left in a registry."""

    token: str
    composition_id: str
    n_states: dict[str, int]


def wait_job(http: Any, job_id: str, timeout: float = 120.0) -> dict[str, Any]:
    """Poll ``GET /api/v1/jobs/{id}`` until the job finishes; it must succeed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job: dict[str, Any] = http.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed"):
            assert job["status"] == "succeeded", job["error"]
            return job
        time.sleep(0.1)
    raise TimeoutError(f"job {job_id} did not finish")


def populate(http: Any, token: str, bundles: dict[str, Path]) -> Populated:
    """Register the bundles, compose ``phi1 & phi2`` (validated) and validate ``phi1``, all
    through the API, as the demo does; wait for every job."""
    auth = {"Authorization": f"Bearer {token}"}
    n_states = {}
    for name, path in bundles.items():
        with path.open("rb") as f:
            answer = http.post("/api/v1/skills", files={"bundle": f}, headers=auth)
        assert answer.status_code == 201, answer.text
        n_states[name] = http.get(f"/api/v1/skills/{name}/versions/1/fspa").json()["n_states"]
    answer = http.post(
        "/api/v1/compositions",
        json={"formula": "phi1 & phi2", "validate": {"episodes": EPISODES}},
        headers=auth,
    )
    assert answer.status_code == 202, answer.text
    submitted = answer.json()
    validation = http.post(
        "/api/v1/validations", json={"skill": "phi1", "episodes": EPISODES}, headers=auth
    )
    assert validation.status_code == 202, validation.text
    wait_job(http, submitted["job"]["id"])
    composition_id = submitted["composition"]["id"]
    composition = http.get(f"/api/v1/compositions/{composition_id}").json()
    for v in composition["validations"]:
        wait_job(http, v["job"]["id"])
    wait_job(http, validation.json()["job"]["id"])
    return Populated(token, composition_id, n_states)


@dataclass
class UI:
    """A TestClient of an app holding the demo's registry."""

    client: TestClient
    data: Populated
    settings: Settings


def served_populated(url: str, token: str, bundles: dict[str, Path]) -> Populated:
    """:func:`populate` over real HTTP."""
    with httpx.Client(base_url=url, timeout=60) as http:
        return populate(http, token, bundles)
