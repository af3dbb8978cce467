"""Composition by specification on the grid world: AND, OR, nesting, one stored conjunction,
a missing part; the policy composed by spec succeeds exactly as the one composed by name."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from spec_served import exact_bundles, serve_bundles, wait_job

from skillbank.registry.models import CompositionRow
from skillbank.skills.bundle import SkillBundle

GRID = "skillbank/GridWorld-v0"
V1 = "/api/v1"
SKILLS = {"phi1": "F r & F g", "phi2": "F b", "reach_r": "F r", "reach_g": "F g"}


@pytest.fixture(scope="module")
def bundles() -> dict[str, SkillBundle]:
    return exact_bundles(SKILLS)


@pytest.fixture
def served(
    database_url: str, bundles: dict[str, SkillBundle], tmp_path: Path
) -> Iterator[tuple[FastAPI, TestClient, dict[str, str]]]:
    yield from serve_bundles(database_url, bundles, tmp_path)


def _compose(served: Any, **body: Any) -> Any:
    _, client, headers = served
    return client.post(f"{V1}/compositions", json=body, headers=headers)


def _by_spec(served: Any, spec: str, **body: Any) -> Any:
    return _compose(served, spec=spec, world="grid", **body)


def _exact_success(served: Any, answer: Any) -> float:
    client = served[1]
    assert answer.status_code == 202, answer.text
    job = wait_job(client, answer.json()["job"]["id"])
    assert job["status"] == "succeeded", job["error"]
    cid = answer.json()["composition"]["id"]
    comp = client.get(f"{V1}/compositions/{cid}").json()
    return float(comp["record"]["exact"]["composed"]["success"])


@pytest.mark.parametrize(
    ("spec", "query", "n_skills"),
    [
        ("F r & F g & F b", "phi1@1 & phi2@1", 2),  # a stored conjunction serves two conjuncts
        ("F b | (F g & F r)", "phi2@1 | phi1@1", 2),
        ("(F r | F b) & F g", "(reach_r@1 | phi2@1) & reach_g@1", 3),
        ("F g & F r", "phi1@1", 1),  # the whole spec is one stored skill
        ("F(r & F g) | F(g & F r) | F b", "phi1@1 | phi2@1", 2),
    ],
)
def test_specs_are_composed_from_the_fewest_stored_skills(
    served: Any, spec: str, query: str, n_skills: int
) -> None:
    answer = _by_spec(served, spec)
    assert answer.status_code == 202, answer.text
    composition = answer.json()["composition"]
    assert composition["formula"] == query
    by_spec = composition["by_spec"]
    assert (by_spec["spec"], by_spec["world"], by_spec["query"]) == (spec, GRID, query)
    assert len(by_spec["skills"]) == n_skills
    assert by_spec["proof"]["equivalent"] is True and by_spec["proof"]["states_searched"] > 0
    shown = served[1].get(f"{V1}/compositions/{composition['id']}").json()
    assert shown["by_spec"] == by_spec


def test_the_policy_composed_by_spec_succeeds_exactly_as_the_one_composed_by_name(
    served: Any,
) -> None:
    by_spec = _exact_success(served, _by_spec(served, "F r & F g & F b"))
    by_name = _exact_success(served, _compose(served, formula="phi2 & phi1"))
    assert by_spec > 0.95
    assert by_spec == pytest.approx(by_name, abs=1e-9)
    either_spec = _exact_success(served, _by_spec(served, "F b | (F r & F g)"))
    either_name = _exact_success(served, _compose(served, formula="phi1 | phi2"))
    assert either_spec == pytest.approx(either_name, abs=1e-9)


def test_a_missing_part_is_named_with_the_closest_stored_specs(served: Any, error_of: Any) -> None:
    answer = _by_spec(served, "F(r & F g) & F b")
    assert answer.status_code == 422, answer.text
    error = error_of(answer)
    assert error["code"] == "spec_not_covered"
    assert "F(r & F g)" in error["message"]
    (missing,) = error["details"]["uncovered"]
    assert missing["formula"] == "F(r & F g)"
    # visiting r then g satisfies F r & F g, F r and F g: those stored specs are implied by it
    assert {c["skill"] for c in missing["implied_by_it"]} == {"phi1@1", "reach_r@1", "reach_g@1"}
    assert missing["implies_it"] == []
    with served[0].state.registry.session() as s:
        assert s.query(CompositionRow).count() == 0


@pytest.mark.parametrize(
    ("body", "code", "needle"),
    [
        ({"spec": "F (r &", "world": "grid"}, "spec_syntax_error", "column"),
        ({"spec": "F r", "world": "gridd"}, "world_error", "did you mean"),
        ({"spec": "F r", "world": "skillbank/Plates-v0"}, "unknown_predicate", "'r'"),
        ({"spec": " & ".join(["F r"] * 25_000), "world": "grid"}, "validation_error", "spec"),
        ({"spec": "F r"}, "validation_error", "world"),
        ({"spec": "F r", "world": "grid", "formula": "phi1"}, "validation_error", "one of"),
    ],
)
def test_bad_specs_are_clear_4xx_and_nothing_is_stored(
    served: Any, body: dict[str, Any], code: str, needle: str, error_of: Any
) -> None:
    answer = _compose(served, **body)
    assert 400 <= answer.status_code < 500, answer.text
    error = error_of(answer)
    assert error["code"] == code and needle in error["message"], error
    with served[0].state.registry.session() as s:
        assert s.query(CompositionRow).count() == 0
