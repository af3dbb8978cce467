"""Skills found by meaning: fingerprints, equivalent_to, implies, uses; registration warnings
and the re-upload of the same bundle; bad input (on SQLite and PostgreSQL)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from skillbank.registry.models import VersionRow
from skillbank.skills.bundle import save_bundle

V1 = "/api/v1"
GRID = "skillbank/GridWorld-v0"

#: A dozen skills; rg and gr have the same language, as have eventually_b and not_never_b.
SKILLS = [
    ("rg", "F r & F g"),
    ("gr", "F(r & F g) | F(g & F r)"),
    ("r_then_g", "F(r & F g)"),
    ("reach_r", "F r"),
    ("reach_g", "F g"),
    ("eventually_b", "F b"),
    ("not_never_b", "!(G !b)"),
    ("avoid_b", "G !b"),
    ("rgb", "F r & F g & F b"),
    ("r_until_g", "!g U r"),
    ("r_or_b", "F r | F b"),
    ("next_r", "X r"),
]


def _upload(client: TestClient, path: Path, headers: dict[str, str]) -> Any:
    with open(path, "rb") as fh:
        return client.post(
            f"{V1}/skills", files={"bundle": ("b.zip", fh, "application/zip")}, headers=headers
        )


@pytest.fixture
def stocked(
    client: TestClient, auth: dict[str, dict[str, str]], bundle_factory: Any, tmp_path: Path
) -> dict[str, Any]:
    answers = {}
    for name, spec in SKILLS:
        path = tmp_path / f"{name}.zip"
        save_bundle(bundle_factory(name=name, spec=spec), path)
        answer = _upload(client, path, auth["write"])
        assert answer.status_code == 201, answer.text
        answers[name] = answer.json()
    return answers


def _search(client: TestClient, **params: str) -> Any:
    return client.get(f"{V1}/skills", params=params)


def _names(answer: Any) -> list[str]:
    return sorted({m["name"] for m in answer.json()["matches"]})


def test_fingerprints_are_shown_and_equal_for_equal_languages(
    stocked: dict[str, Any], client: TestClient
) -> None:
    prints = {name: answer["fingerprint"] for name, answer in stocked.items()}
    assert all(len(p) == 64 for p in prints.values())
    assert prints["rg"] == prints["gr"]
    assert prints["eventually_b"] == prints["not_never_b"]
    assert len(set(prints.values())) == len(SKILLS) - 2
    shown = client.get(f"{V1}/skills/rg/versions/1").json()
    assert shown["fingerprint"] == prints["rg"]


def test_equivalent_to_finds_the_skills_of_the_same_language(
    stocked: dict[str, Any], client: TestClient
) -> None:
    answer = _search(client, world="grid", equivalent_to="F g & F r")
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert _names(answer) == ["gr", "rg"]
    assert [s["name"] for s in body["data"]] == ["gr", "rg"] and body["count"] == 2
    assert body["fingerprint"] == stocked["rg"]["fingerprint"]
    assert all(m["relation"] == "equivalent" and m["states_searched"] > 0 for m in body["matches"])
    assert _names(_search(client, world=GRID, equivalent_to="F b")) == [
        "eventually_b",
        "not_never_b",
    ]
    assert _names(_search(client, world="grid", equivalent_to="F(g & F r)")) == []


def test_implies_finds_the_skills_whose_every_success_satisfies_the_spec(
    stocked: dict[str, Any], client: TestClient
) -> None:
    answer = _search(client, world="grid", implies="F r")
    # every trajectory these accept visits r; r_or_b's may visit b only
    assert _names(answer) == ["gr", "next_r", "r_then_g", "r_until_g", "reach_r", "rg", "rgb"]
    assert answer.json()["scanned"] == len(SKILLS) and not answer.json()["truncated"]
    assert _names(_search(client, world="grid", implies="F r | F b")) == [
        "eventually_b",
        "gr",
        "next_r",
        "not_never_b",
        "r_or_b",
        "r_then_g",
        "r_until_g",
        "reach_r",
        "rg",
        "rgb",
    ]
    assert _names(_search(client, world="grid", implies="G !b")) == ["avoid_b"]
    narrowed = _search(client, world="grid", implies="F r", uses="b", prefix="rg")
    assert _names(narrowed) == ["rgb"]


def test_uses_filters_by_predicate(stocked: dict[str, Any], client: TestClient) -> None:
    body = _search(client, uses="b").json()
    assert [s["name"] for s in body["data"]] == [
        "avoid_b",
        "eventually_b",
        "not_never_b",
        "r_or_b",
        "rgb",
    ]


def test_registering_an_equivalent_spec_warns_and_the_same_bundle_is_not_copied(
    client: TestClient, auth: dict[str, dict[str, str]], bundle_factory: Any, tmp_path: Path
) -> None:
    save_bundle(bundle_factory(name="rg", spec="F r & F g"), tmp_path / "rg.zip")
    save_bundle(bundle_factory(name="gr", spec="F g & F r"), tmp_path / "gr.zip")
    first = _upload(client, tmp_path / "rg.zip", auth["write"])
    assert first.status_code == 201 and first.json()["warnings"] == []
    second = _upload(client, tmp_path / "gr.zip", auth["write"])
    assert second.status_code == 201
    (warning,) = second.json()["warnings"]
    assert (warning["code"], warning["skill"], warning["version"]) == ("equivalent_spec", "rg", 1)
    again = _upload(client, tmp_path / "rg.zip", auth["write"])
    assert again.status_code == 200, again.text
    assert (again.json()["name"], again.json()["version"]) == ("rg", 1)
    assert again.headers["location"] == f"{V1}/skills/rg/versions/1"
    skill = client.get(f"{V1}/skills/rg").json()
    assert [v["version"] for v in skill["versions"]] == [1]
    # another bundle (other critic values) of the same skill is a new version
    save_bundle(bundle_factory(name="rg", spec="F r & F g", seed=3), tmp_path / "rg3.zip")
    assert _upload(client, tmp_path / "rg3.zip", auth["write"]).json()["version"] == 2


@pytest.mark.parametrize(
    ("params", "code", "needle"),
    [
        ({"world": "grid", "equivalent_to": "F (r &"}, "spec_syntax_error", "column"),
        ({"world": "grid", "equivalent_to": "F psi_r"}, "unknown_predicate", "psi_r"),
        ({"world": "gridd", "equivalent_to": "F r"}, "world_error", "did you mean"),
        ({"world": "skillbank/Plates-v0", "implies": "F r"}, "unknown_predicate", "'r'"),
        ({"equivalent_to": "F r"}, "config_error", "world"),
        ({"world": "grid", "equivalent_to": "F r", "implies": "F g"}, "config_error", "one of"),
    ],
)
def test_bad_searches_are_clear_422s(
    client: TestClient, params: dict[str, str], code: str, needle: str, error_of: Any
) -> None:
    answer = _search(client, **params)
    assert answer.status_code == 422, answer.text
    error = error_of(answer)
    assert error["code"] == code and needle in error["message"], error


def test_a_long_spec_is_refused_and_nothing_is_stored(client: TestClient, app: Any) -> None:
    # (a 100 KB one cannot even be sent in a URL; POST /compositions refuses it in a body)
    spec = " & ".join(["F r"] * 25_000)
    answer = client.get(f"{V1}/skills", params={"world": "grid", "equivalent_to": spec[:5000]})
    assert answer.status_code == 422 and "at most 4000" in answer.text
    with app.state.registry.session() as s:
        assert s.query(VersionRow).count() == 0
