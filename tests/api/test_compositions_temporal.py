"""Temporal composition through the API: the fallback only when asked for, the dry run, the
job's exact figures, and clear errors with nothing stored."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from spec_served import exact_bundles, serve_bundles, wait_job

from skillbank.registry.models import CompositionRow
from skillbank.runtime import load_policy
from skillbank.skills.bundle import SkillBundle

GRID = "skillbank/GridWorld-v0"
V1 = "/api/v1"
PRIMITIVES = {"reach_r": "F r", "reach_g": "F g", "reach_b": "F b"}


@pytest.fixture(scope="module")
def bundles() -> dict[str, SkillBundle]:
    return exact_bundles(PRIMITIVES)


@pytest.fixture
def served(
    database_url: str, bundles: dict[str, SkillBundle], tmp_path: Path
) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    yield from serve_bundles(database_url, bundles, tmp_path)


def _post(served: Any, **body: Any) -> Any:
    _, client, headers = served
    return client.post(f"{V1}/compositions", json={"world": "grid", **body}, headers=headers)


def _stored(served: Any) -> int:
    with served[0].state.registry.session() as s:
        return int(s.query(CompositionRow).count())


def test_a_sequence_is_refused_without_temporal_with_one_error_shape(
    served: Any, error_of: Any
) -> None:
    answer = _post(served, spec="F(b & F r)")
    assert answer.status_code == 422, answer.text
    error = error_of(answer)
    assert error["code"] == "spec_not_covered" and error["details"]["mode"] == "boolean"
    (missing,) = error["details"]["uncovered"]
    assert missing["kind"] == "subformula" and missing["formula"] == "F(b & F r)"
    assert _stored(served) == 0


def test_each_missing_piece_comes_with_the_training_request_that_covers_it(
    served: Any, error_of: Any
) -> None:
    app, client, headers = served
    app.state.registry.archive_version("reach_g", 1)  # nothing live pursues g any more
    answer = _post(served, spec="F(r & F g)", temporal=True)
    assert answer.status_code == 422, answer.text
    error = error_of(answer)
    assert error["details"]["mode"] == "temporal"
    pieces = error["details"]["uncovered"]
    temporal = [p for p in pieces if p["kind"] == "guard"]
    assert [p["formula"] for p in temporal] == ["F g"]
    assert all(p["training_request"]["spec"] == p["formula"] for p in pieces)
    request = temporal[0]["training_request"]
    assert request["world"] == GRID and request["algorithm"] == "tabular_q"
    posted = client.post(f"{V1}/trainings", json={**request, "budget": 1000}, headers=headers)
    assert posted.status_code in (201, 202), posted.text


def test_the_dry_run_returns_the_plan_and_stores_nothing(served: Any) -> None:
    answer = _post(served, spec="F(b & F r)", temporal=True, dry_run=True)
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert body["dry_run"] is True and body["mode"] == "temporal"
    plan = body["plan"]
    kinds = sorted(s["kind"] for s in plan["states"])
    assert kinds == ["exact", "final", "option"]
    exact = next(s for s in plan["states"] if s["kind"] == "exact")
    assert exact["terms"][0]["skills"] == ["reach_r@1"]
    option = next(s for s in plan["states"] if s["kind"] == "option")
    assert option["guarantee"].startswith("validated only")
    assert option["terms"][0]["skills"] == ["reach_b@1"]
    assert _stored(served) == 0


def test_a_temporal_composition_is_near_the_optimum_and_its_policy_follows_the_spec(
    served: Any,
) -> None:
    _, client, headers = served
    answer = _post(served, spec="F(r & F(g & F b))", temporal=True)
    assert answer.status_code == 202, answer.text
    composition = answer.json()["composition"]
    assert composition["by_spec"]["mode"] == "temporal"
    assert composition["options"]["temporal"] == "F(r & F(g & F b))"
    job = wait_job(client, answer.json()["job"]["id"])
    assert job["status"] == "succeeded", job["error"]
    shown = client.get(f"{V1}/compositions/{composition['id']}").json()
    exact = shown["record"]["exact"]["composed"]
    assert exact["success"] >= exact["optimal_success"] - 0.05
    counts = shown["record"]["temporal"]["counts"]
    assert counts["option"] == 2 and counts["exact"] == 1
    policy = client.get(f"{V1}/compositions/{composition['id']}/policy", headers=headers)
    assert policy.status_code == 200
    loaded = load_policy(policy.content)
    assert loaded.temporal is not None
    assert loaded.manifest["temporal"]["spec"] == "F(r & F(g & F b))"
    again = _post(served, spec="F(r & F(g & F b))", temporal=True)
    assert again.status_code == 200 and again.json()["composition"]["id"] == composition["id"]


@pytest.mark.parametrize(
    ("body", "code", "needle"),
    [
        ({"spec": "F(r & F purple)", "temporal": True}, "unknown_predicate", "purple"),
        (
            {"spec": "F(r & F g)", "temporal": True, "options": {"temporal": "F r"}},
            "config_error",
            "temporal",
        ),
        ({"formula": "reach_r", "dry_run": True, "world": None}, "validation_error", "spec"),
    ],
)
def test_bad_temporal_requests_are_clear_4xx_and_nothing_is_stored(
    served: Any, body: dict[str, Any], code: str, needle: str, error_of: Any
) -> None:
    if body.get("world", "grid") is None:
        body = {k: v for k, v in body.items() if k != "world"}
        _, client, headers = served
        answer = client.post(f"{V1}/compositions", json=body, headers=headers)
    else:
        answer = _post(served, **body)
    assert 400 <= answer.status_code < 500, answer.text
    error = error_of(answer)
    assert error["code"] == code and needle in error["message"], error
    assert _stored(served) == 0


def test_non_actionable_predicates_only_are_refused(served: Any, error_of: Any) -> None:
    _, client, headers = served
    body = {"spec": "F hand_in_sight & F(hand_in_sight & X !hand_in_sight)", "world": "plates_ee"}
    answer = client.post(f"{V1}/compositions", json={**body, "temporal": True}, headers=headers)
    assert answer.status_code == 422, answer.text
    assert "cannot make true" in error_of(answer)["message"]
    assert _stored(served) == 0
