"""Operand references as written, stale compositions, recomposition and lineage both ways.

A composition keeps the references its request wrote; every read resolves them again and says
which moved (``stale``, ``moved``); ``POST .../recompose`` composes them again only when asked.
A version shows where it came from (``lineage``, ``finetuned_from``) and a composition lists
the versions fine-tuned from it (``finetuned``). Most tests queue compositions on an app with
no job worker: staleness and recomposition do not need a composition to have run.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.registry.compositions import WRITTEN_FORMULA
from skillbank.registry.models import CompositionOperandRow, CompositionRow
from skillbank.registry.store import Origin
from skillbank.skills.bundle import Lineage, LineageParent, SkillBundle, save_bundle

GRID = "skillbank/GridWorld-v0"


def grid_bundle(name: str, spec: str, label: str = "") -> SkillBundle:
    """An exactly solved grid-world skill (value iteration, tabular critic)."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(discount=0.95, tol=1e-6, eval_episodes=2)
    bundle: SkillBundle = to_bundle(train_skill(GRID, spec, config), name, label)
    return bundle


@pytest.fixture(scope="module")
def bundles() -> dict[str, SkillBundle]:
    phi2 = grid_bundle("phi2", "F b")

    def labelled(label: str) -> SkillBundle:
        # another bundle of phi2: a new version (the same bundle again is not one)
        return dataclasses.replace(
            phi2, manifest=phi2.manifest.model_copy(update={"version_label": label})
        )

    return {
        "phi1": grid_bundle("phi1", "F r & F g"),
        "phi2": phi2,
        "phi2_v2": labelled("v2"),
        "phi2_v3": labelled("v3"),
    }


def make_app(database_url: str, workers: int) -> FastAPI:
    migrate_fresh(database_url)
    return create_app(Settings(database_url=database_url, workers=workers, chunk_size=64 * 1024))


@dataclasses.dataclass
class Served:
    app: FastAPI
    client: TestClient
    headers: dict[str, str]
    register: Callable[..., Any]

    @property
    def registry(self) -> Any:
        return self.app.state.registry

    def compose(self, formula: str, **body: Any) -> Any:
        return self.client.post(
            "/api/v1/compositions", json={"formula": formula, **body}, headers=self.headers
        )

    def recompose(self, cid: str, **kwargs: Any) -> Any:
        return self.client.post(
            f"/api/v1/compositions/{cid}/recompose", headers=self.headers, **kwargs
        )

    def get(self, cid: str) -> dict[str, Any]:
        answer = self.client.get(f"/api/v1/compositions/{cid}")
        assert answer.status_code == 200, answer.text
        body: dict[str, Any] = answer.json()
        return body


def _served(
    database_url: str, workers: int, bundles: dict[str, SkillBundle], tmp_path: Path
) -> Iterator[Served]:
    app = make_app(database_url, workers=workers)
    registry = app.state.registry

    def register(key: str | SkillBundle, origin: Origin | None = None) -> Any:
        path = tmp_path / f"bundle-{time.monotonic_ns()}.zip"
        save_bundle(bundles[key] if isinstance(key, str) else key, path)
        return registry.register_bundle(path, origin=origin)

    secret = tokens.create_token(registry.db, ["write"], "composer")[0]
    with TestClient(app) as client:
        yield Served(app, client, {"Authorization": f"Bearer {secret}"}, register)
    registry.db.dispose()


@pytest.fixture
def served(database_url: str, bundles: dict[str, SkillBundle], tmp_path: Path) -> Iterator[Served]:
    """The app with no job worker: compositions stay queued."""
    yield from _served(database_url, 0, bundles, tmp_path)


@pytest.fixture
def running(database_url: str, bundles: dict[str, SkillBundle], tmp_path: Path) -> Iterator[Served]:
    """The app with one job worker: compositions run."""
    yield from _served(database_url, 1, bundles, tmp_path)


def created(answer: Any) -> str:
    assert answer.status_code == 202, answer.text
    cid: str = answer.json()["composition"]["id"]
    return cid


def refs(composition: dict[str, Any]) -> list[tuple[str, int, int | None]]:
    return [(r["reference"], r["was"], r["now"]) for r in composition["references"]]


def moved(composition: dict[str, Any]) -> list[tuple[str, int, int | None]]:
    return [(r["reference"], r["was"], r["now"]) for r in composition["moved"]]


def wait_job(client: TestClient, job_id: str, timeout: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job: dict[str, Any] = client.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed"):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish")


def test_a_newer_latest_makes_a_composition_stale_and_recompose_composes_it(
    served: Served,
) -> None:
    served.register("phi1"), served.register("phi2")
    cid = created(served.compose("phi1 & phi2@latest", method="average"))
    c = served.get(cid)
    assert c["written_formula"] == "phi1 & phi2@latest"
    assert [o["references"] for o in c["operands"]] == [["phi1"], ["phi2"]]
    assert refs(c) == [("phi1", 1, 1), ("phi2", 1, 1)]
    assert (c["stale"], c["moved"], c["recomposed_from"], c["recomposed_as"]) == (
        False,
        [],
        None,
        [],
    )
    assert "nothing moved" in c["stale_note"]
    # nothing moved: recomposing would change nothing, and says so
    refused = served.recompose(cid)
    assert refused.status_code == 409, refused.text
    assert "not stale" in refused.json()["error"]["message"]

    served.register("phi2_v2")
    c = served.get(cid)
    assert c["stale"] is True and moved(c) == [("phi2", 1, 2)]
    assert "phi2 resolves to phi2@2 now (was phi2@1)" in c["stale_note"]
    listed = served.client.get("/api/v1/compositions").json()["data"]
    assert [(x["id"], x["stale"], moved(x)) for x in listed] == [(cid, True, [("phi2", 1, 2)])]
    # the composition itself is what it was: only its reading says what moved
    assert c["formula"] == "phi1@1 & phi2@1" and c["status"] == "queued"

    answer = served.recompose(cid)
    new = created(answer)
    assert answer.headers["location"] == f"/api/v1/compositions/{new}"
    body = answer.json()
    assert body["queued"] is True and body["job"]["kind"] == "composition"
    n = served.get(new)
    assert n["formula"] == "phi1@1 & phi2@2" and n["written_formula"] == "phi1 & phi2@latest"
    assert (n["method"], n["options"]) == ("average", c["options"])
    assert (n["recomposed_from"], n["stale"]) == (cid, False)
    assert refs(n) == [("phi1", 1, 1), ("phi2", 2, 2)]
    old = served.get(cid)
    assert old["recomposed_as"] == [new] and old["stale"] is True
    # asked again: the same recomposition, not another one
    again = served.recompose(cid)
    assert again.status_code == 200 and again.json()["queued"] is False
    assert again.json()["composition"]["id"] == new
    assert served.get(cid)["recomposed_as"] == [new]


def test_a_moved_alias_makes_a_composition_stale(served: Served) -> None:
    served.register("phi1"), served.register("phi2"), served.register("phi2_v2")
    served.registry.set_alias("phi2", "prod", 1)
    cid = created(served.compose("phi1 & phi2@prod"))
    assert served.get(cid)["stale"] is False
    served.registry.set_alias("phi2", "prod", 2)
    c = served.get(cid)
    assert c["stale"] is True and moved(c) == [("phi2@prod", 1, 2)]
    new = created(served.recompose(cid))
    assert served.get(new)["formula"] == "phi1@1 & phi2@2"
    # the alias moved back: the old composition is up to date again, the new one stale
    served.registry.set_alias("phi2", "prod", 1)
    assert served.get(cid)["stale"] is False
    assert moved(served.get(new)) == [("phi2@prod", 2, 1)]


def test_a_pinned_reference_never_moves(served: Served) -> None:
    served.register("phi1"), served.register("phi2")
    cid = created(served.compose("phi2@1 | phi1@1"))
    served.register("phi2_v2"), served.register("phi2_v3")
    c = served.get(cid)
    assert refs(c) == [("phi2@1", 1, 1), ("phi1@1", 1, 1)]
    assert (c["stale"], c["moved"]) == (False, [])
    assert served.recompose(cid).status_code == 409
    assert served.client.get("/api/v1/compositions").json()["count"] == 1


def test_references_merged_into_one_component_are_each_kept_and_recomposed(
    served: Served,
) -> None:
    served.register("phi2")
    served.registry.set_alias("phi2", "prod", 1)
    cid = created(served.compose("phi2 | phi2@prod"))
    c = served.get(cid)
    # both references resolved to phi2@1: one component, both references kept
    assert c["formula"] == "phi2@1 | phi2@1"
    assert [o["references"] for o in c["operands"]] == [["phi2", "phi2@prod"]]
    assert refs(c) == [("phi2", 1, 1), ("phi2@prod", 1, 1)]
    served.register("phi2_v2")
    c = served.get(cid)
    assert moved(c) == [("phi2", 1, 2)]
    n = served.get(created(served.recompose(cid)))
    # the query as written is composed again: now two components
    assert n["formula"] == "phi2@2 | phi2@1"
    assert [o["references"] for o in n["operands"]] == [["phi2"], ["phi2@prod"]]


def test_references_too_long_for_one_component_are_refused_and_nothing_stored(
    served: Served, error_of: Callable[[Any], dict[str, Any]]
) -> None:
    served.register("phi2")
    aliases = [letter * 64 for letter in "abc"]
    for alias in aliases:
        served.registry.set_alias("phi2", alias, 1)
    refused = served.compose(" | ".join(f"phi2@{a}" for a in aliases))
    assert refused.status_code == 422
    assert "exceed 200 characters together" in error_of(refused)["message"]
    assert served.client.get("/api/v1/compositions").json()["count"] == 0
    # nothing queued by the refusal (the registration queued the skill's own exact figures)
    jobs = served.client.get("/api/v1/jobs").json()["data"]
    assert {j["kind"] for j in jobs} <= {"skill_exact"}
    # two of them fit
    assert created(served.compose(" | ".join(f"phi2@{a}" for a in aliases[:2])))


def test_an_alias_now_on_an_archived_version_is_said_and_recomposing_it_refused(
    served: Served,
) -> None:
    served.register("phi1"), served.register("phi2"), served.register("phi2_v2")
    served.registry.set_alias("phi2", "prod", 1)
    cid = created(served.compose("phi1 & phi2@prod"))
    served.registry.set_alias("phi2", "prod", 2)
    served.registry.archive_version("phi2", 2)
    c = served.get(cid)
    (ref,) = c["moved"]
    assert (ref["reference"], ref["was"], ref["now"], ref["now_archived"]) == (
        "phi2@prod",
        1,
        2,
        True,
    )
    assert "archived" in ref["reason"] and c["stale"] is True
    refused = served.recompose(cid)
    assert refused.status_code == 409 and "archived" in refused.json()["error"]["message"]
    assert served.client.get("/api/v1/compositions").json()["count"] == 1


def test_an_alias_that_no_longer_exists_resolves_to_no_version_and_says_so(
    served: Served,
) -> None:
    from skillbank.registry.models import AliasRow

    served.register("phi1"), served.register("phi2")
    served.registry.set_alias("phi2", "prod", 1)
    cid = created(served.compose("phi1 & phi2@prod"))
    # the API deletes no alias; one removed from the database is read as gone
    with served.registry.db.session(write=True) as s:
        s.execute(sa.delete(AliasRow))
    c = served.get(cid)
    (ref,) = c["moved"]
    assert (ref["reference"], ref["was"], ref["now"]) == ("phi2@prod", 1, None)
    assert ref["reason"] == "phi2 has no alias 'prod'" and c["stale"] is True
    assert "phi2@prod resolves to no version now" in c["stale_note"]
    refused = served.recompose(cid)
    assert refused.status_code == 404 and "prod" in refused.json()["error"]["message"]
    assert served.client.get("/api/v1/compositions").json()["count"] == 1


def test_a_composition_stored_without_references_is_of_unknown_staleness(
    served: Served,
) -> None:
    served.register("phi1"), served.register("phi2")
    cid = created(served.compose("phi1 & phi2"))
    # as a composition stored before references were kept (revision 0005) reads
    with served.registry.db.session(write=True) as s:
        s.execute(sa.update(CompositionOperandRow).values(reference=None))
        row = s.get(CompositionRow, cid)
        assert row is not None and WRITTEN_FORMULA in row.options
        row.options = {k: v for k, v in row.options.items() if k != WRITTEN_FORMULA}
    served.register("phi2_v2")
    c = served.get(cid)
    assert (c["references"], c["stale"], c["moved"], c["written_formula"]) == (
        None,
        None,
        [],
        None,
    )
    assert [o["references"] for o in c["operands"]] == [None, None]
    assert "not recorded" in c["stale_note"]
    refused = served.recompose(cid)
    assert refused.status_code == 409 and "not recorded" in refused.json()["error"]["message"]
    # composed again as written: the same composition, which keeps these references now
    again = served.compose("phi1 & phi2@1")
    assert again.status_code == 200 and again.json()["composition"]["id"] == cid
    c = served.get(cid)
    assert refs(c) == [("phi1", 1, 1), ("phi2@1", 1, 1)] and c["stale"] is False
    assert c["written_formula"] == "phi1 & phi2@1"


def test_recompose_refuses_unknown_and_malformed_ids_and_needs_write_access(
    served: Served, error_of: Callable[[Any], dict[str, Any]]
) -> None:
    served.register("phi2")
    cid = created(served.compose("phi2"))
    unknown = served.recompose("0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b")
    assert unknown.status_code == 404 and error_of(unknown)["code"] == "not_found"
    assert served.recompose("not-an-id").status_code == 422
    assert served.client.post(f"/api/v1/compositions/{cid}/recompose").status_code == 401
    read = tokens.create_token(served.registry.db, ["read"], "reader")[0]
    forbidden = served.client.post(
        f"/api/v1/compositions/{cid}/recompose", headers={"Authorization": f"Bearer {read}"}
    )
    assert forbidden.status_code == 403
    served.register("phi2_v2")
    bad = served.recompose(cid, json={"validate": {"episodes": "many"}})
    assert bad.status_code == 422
    assert served.client.get("/api/v1/compositions").json()["count"] == 1


def test_a_failed_composition_is_recomposed_only_once_a_reference_moved(
    running: Served, monkeypatch: pytest.MonkeyPatch
) -> None:
    import skillbank.workers.composition_job as composition_job

    def broken(*_args: Any, **_kwargs: Any) -> Any:
        raise RuntimeError("extraction diverged")

    running.register("phi2")
    monkeypatch.setattr(composition_job, "compose", broken)
    first = running.compose("phi2").json()
    assert wait_job(running.client, first["job"]["id"])["status"] == "failed"
    cid = first["composition"]["id"]
    refused = running.recompose(cid)
    assert refused.status_code == 409
    assert "retries the failed composition" in refused.json()["error"]["message"]
    monkeypatch.undo()
    running.register("phi2_v2")
    answer = running.recompose(cid, json={"validate": {"episodes": 2}})
    new = created(answer)
    assert wait_job(running.client, answer.json()["job"]["id"])["status"] == "succeeded"
    n = running.get(new)
    assert (n["status"], n["formula"], n["recomposed_from"]) == ("succeeded", "phi2@2", cid)
    assert len(n["validations"]) == 1
    old = running.get(cid)
    assert (old["status"], old["recomposed_as"]) == ("failed", [new])


def test_a_composition_by_spec_records_the_pinned_choice_and_does_not_go_stale(
    served: Served,
) -> None:
    served.register("phi2")
    answer = served.client.post(
        "/api/v1/compositions", json={"spec": "F b", "world": "grid"}, headers=served.headers
    )
    cid = created(answer)
    c = served.get(cid)
    assert c["by_spec"] is not None and refs(c) == [("phi2@1", 1, 1)]
    served.register("phi2_v2")
    c = served.get(cid)
    assert c["stale"] is False and "chosen by specification" in c["stale_note"]
    refused = served.recompose(cid)
    assert refused.status_code == 409 and "spec" in refused.json()["error"]["message"]


def test_a_version_shows_its_lineage_and_its_composition_lists_what_was_finetuned(
    served: Served, bundles: dict[str, SkillBundle]
) -> None:
    served.register("phi1")
    plain = served.client.get("/api/v1/skills/phi1/versions/1").json()
    assert (plain["lineage"], plain["finetuned_from"]) == (None, None)

    lineage = Lineage(
        method="fine_tune",
        parents=(LineageParent(name="phi1", version=1, role="init"),),
        details={"steps": 100},
    )
    phi2 = bundles["phi2"]
    served.register(
        dataclasses.replace(phi2, manifest=phi2.manifest.model_copy(update={"lineage": lineage}))
    )
    got = served.client.get("/api/v1/skills/phi2/versions/1").json()
    assert got["lineage"] == lineage.model_dump(mode="json")
    assert got["lineage"]["parents"][0] == {
        "name": "phi1",
        "version": 1,
        "role": "init",
        "bundle_sha256": "",
    }
    assert got["finetuned_from"] is None

    cid = created(served.compose("phi1 & phi2"))
    assert served.get(cid)["finetuned"] == []
    recorded = {
        "method": "fine_tune",
        "composition": cid,
        "components": [{"skill": "phi1", "version": 1}, {"skill": "phi2", "version": 1}],
        "config": {"n_updates": 10},
    }
    version = served.register("phi2_v2", Origin(finetuned_from=cid, lineage=recorded))
    got = served.client.get(f"/api/v1/skills/phi2/versions/{version.version}").json()
    assert (got["lineage"], got["finetuned_from"]) == (recorded, cid)
    c = served.get(cid)
    assert c["finetuned"] == [{"name": "phi2", "version": version.version}]
    listed = served.client.get("/api/v1/compositions").json()["data"]
    assert listed[0]["finetuned"] == c["finetuned"]


def test_reading_compositions_costs_the_same_queries_for_any_page_size(
    served: Served,
) -> None:
    """The references' current versions, the recompositions and fine-tuned versions are read
    in batches: a page of twelve costs the queries of a page of two."""
    served.register("phi1"), served.register("phi2"), served.register("phi2_v2")
    served.registry.set_alias("phi2", "prod", 1)
    registry = served.registry
    statements: list[str] = []

    def count(conn: Any, cursor: Any, statement: str, *args: Any) -> None:
        statements.append(statement)

    def listing_queries() -> tuple[int, int]:
        statements.clear()
        sa.event.listen(registry.db.engine, "before_cursor_execute", count)
        try:
            page = served.client.get("/api/v1/compositions?limit=200").json()
        finally:
            sa.event.remove(registry.db.engine, "before_cursor_execute", count)
        assert all(c["references"] for c in page["data"])
        return len(page["data"]), len(statements)

    seen = []
    made = 0
    for target in (2, 12):
        while made < target:
            formula = ("phi1 & phi2@prod", "phi1@1 | phi2")[made % 2]
            cid = created(served.compose(formula, method="soft", options={"alpha": 1 + made}))
            if made == 1:
                served.register("phi2_v3", Origin(finetuned_from=cid))
            made += 1
        seen.append(listing_queries())
    (small, small_queries), (large, large_queries) = seen
    assert (small, large) == (2, 12)
    assert large_queries == small_queries, (small_queries, large_queries)
