"""The pages as the server renders them (TestClient): content, errors, paging, access."""

from __future__ import annotations

import re
import uuid
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from ui_bulk import clone_skills
from ui_html import Elements, svg_block
from ui_registry import UI, demo_specs

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.registry.jobs import JobStore

# one worker, in this order: the last test adds skills to the module's registry
pytestmark = pytest.mark.xdist_group("ui-pages")


def page(ui: UI, path: str, status: int = 200, **kwargs: Any) -> str:
    answer = ui.client.get(path, **kwargs)
    assert answer.status_code == status, answer.text[:2000]
    assert answer.headers["content-type"].startswith("text/html")
    # the browser loads nothing from elsewhere (the browser tests watch every request too)
    assert "default-src 'self'" in answer.headers["content-security-policy"]
    return answer.text


def test_the_list_shows_the_demo_skills_with_world_spec_version_and_validated_success(
    ui: UI,
) -> None:
    html = page(ui, "/")
    rows = Elements(html).having("tr", "skill")
    assert [r["data-name"] for r in rows] == sorted(demo_specs())
    for name, spec in demo_specs().items():
        assert f'href="/skills/{name}"' in html
        assert f'<code class="spec">{spec.replace("&", "&amp;")}</code>' in html
    assert html.count("skillbank/GridWorld-v0") >= 2
    assert 'href="/skills/phi1/versions/1">v1</a>' in html
    # phi1 was validated on 20 episodes: its rate with the Wilson interval; phi2 was not
    assert re.search(r"\d+/20 = [01]\.\d{3} <span class=\"ci\">\[0\.\d{3}, [01]\.\d{3}\]", html)
    assert html.count("not validated") == 1


def test_the_list_filters_by_world_predicate_and_name_like_the_api(ui: UI) -> None:
    for query, expected in (
        ({"predicate": "b"}, ["phi2"]),
        ({"predicate": "r"}, ["phi1"]),
        ({"prefix": "phi1"}, ["phi1"]),
        ({"world": "skillbank/PlatesEE-v0"}, []),
        ({"world": "skillbank/GridWorld-v0", "prefix": "", "predicate": ""}, ["phi1", "phi2"]),
    ):
        html = page(ui, "/", params=query)
        shown = [r["data-name"] for r in Elements(html).having("tr", "skill")]
        api = ui.client.get("/api/v1/skills", params={k: v for k, v in query.items() if v}).json()
        assert shown == expected == [s["name"] for s in api["data"]], query


def test_a_filter_the_api_would_refuse_is_a_422_page(ui: UI) -> None:
    html = page(ui, "/", 422, params={"predicate": "no spaces allowed"})
    assert "invalid predicate" in html


def test_a_skill_page_shows_spec_automaton_curve_validations_and_download(ui: UI) -> None:
    fspa = ui.client.get("/api/v1/skills/phi1/versions/1/fspa").json()
    html = page(ui, "/skills/phi1")
    assert '<code class="spec" id="spec">F r &amp; F g</code>' in html
    diagram = svg_block(html, "automaton")
    states = Elements(diagram).having("g", "state")
    assert len(states) == fspa["n_states"] == ui.data.n_states["phi1"]
    assert sorted(int(s["data-state"]) for s in states) == list(range(fspa["n_states"]))
    initial = [s for s in states if "initial" in s["class"].split()]
    final = [s for s in states if "final" in s["class"].split()]
    assert [int(s["data-state"]) for s in initial] == [fspa["initial"]]
    assert {int(s["data-state"]) for s in final} == {s["id"] for s in fspa["states"] if s["final"]}
    edges = Elements(diagram).having("g", "edge")
    assert len(edges) == len(fspa["edges"])
    for e in fspa["edges"]:  # every guard is written on its edge
        assert f">{e['guard'].replace('&', '&amp;')}</text>" in diagram
    curve = svg_block(html, "plot")
    record = ui.client.get("/api/v1/skills/phi1/versions/1").json()["training_record"]
    points = re.search(r'<polyline points="([^"]+)"', curve)
    assert points is not None
    assert len(points.group(1).split()) == len(record["return_curve"])
    assert 'href="/api/v1/skills/phi1/versions/1/bundle"' in html
    assert Elements(html).having("tr", "validation")[0]["data-status"] == "succeeded"
    assert "[0." in html and "wilson" in html
    download = ui.client.get("/api/v1/skills/phi1/versions/1/bundle")
    assert download.status_code == 200 and download.content[:2] == b"PK"


def test_a_version_is_shown_by_number_and_by_alias(ui: UI) -> None:
    auth = {"Authorization": f"Bearer {ui.data.token}"}
    answer = ui.client.put(
        "/api/v1/skills/phi2/aliases/production", json={"version": 1}, headers=auth
    )
    assert answer.status_code == 200, answer.text
    by_alias = page(ui, "/skills/phi2/versions/production")
    by_number = page(ui, "/skills/phi2/versions/1")
    assert '<span class="tag">production</span>' in by_alias
    assert "production → <a" in by_number
    assert len(Elements(svg_block(by_number, "automaton")).having("g", "state")) == 2


@pytest.mark.parametrize(
    "path",
    ["/skills/nope", "/skills/phi1/versions/7", "/skills/phi1/versions/nope"],
)
def test_unknown_skills_and_versions_are_404_pages_with_the_api_message(ui: UI, path: str) -> None:
    api = ui.client.get("/api/v1" + path)
    assert api.status_code == 404
    message = api.json()["error"]["message"]
    html = page(ui, path, 404)
    assert "<html" in html and api.json()["error"]["code"] in html
    assert message.replace("'", "&#39;").replace('"', "&#34;") in html


def test_an_unknown_composition_is_a_404_page_with_the_api_message(ui: UI) -> None:
    missing = str(uuid.uuid4())
    api = ui.client.get(f"/api/v1/compositions/{missing}")
    assert api.status_code == 404
    html = page(ui, f"/compositions/{missing}", 404)
    assert api.json()["error"]["message"].replace("'", "&#39;") in html
    assert "no composition" in page(ui, "/compositions/not-an-id", 404)


def test_a_bad_token_is_a_401_page_with_the_api_message(ui: UI) -> None:
    bad = {"Authorization": "Bearer sb_not_a_token"}
    api = ui.client.get("/api/v1/skills", headers=bad)
    assert api.status_code == 401
    html = page(ui, "/", 401, headers=bad)
    assert api.json()["error"]["message"].replace("'", "&#39;") in html
    assert ui.client.get("/", headers=bad).headers["www-authenticate"] == "Bearer"


def test_an_unexpected_error_is_a_500_page_as_the_api_answers_it(
    ui: UI, monkeypatch: pytest.MonkeyPatch
) -> None:
    from skillbank.ui import views

    def broken(*_args: Any, **_kwargs: Any) -> None:
        raise RuntimeError("a bug, with a secret in its message")

    monkeypatch.setattr(views, "list_skills", broken)
    html = page(ui, "/", 500)
    assert "internal server error" in html and "secret" not in html


def test_the_composition_page_shows_operands_product_exact_report_validation_policy(
    ui: UI,
) -> None:
    cid = ui.data.composition_id
    api = ui.client.get(f"/api/v1/compositions/{cid}").json()
    html = page(ui, f"/compositions/{cid}")
    assert "status-succeeded" in html
    for op in api["operands"]:
        assert f'href="/skills/{op["skill"]}/versions/{op["version"]}"' in html
    product = Elements(svg_block(html, "automaton")).having("g", "state")
    assert len(product) == api["product"]["n_states"] == 8
    exact = api["record"]["exact"]["composed"]
    assert f"{exact['success']:.4f}" in html and f"{exact['optimal_success']:.4f}" in html
    assert f"{exact['value_gap']:.4f}" in html
    panels = Elements(svg_block(html, "grid-policy")).having("g", "panel")
    # one panel per product state not yet decided: 8 states, one final
    assert len(panels) == api["product"]["n_states"] - api["product"]["n_final"]
    (validation,) = api["validations"]
    report = validation["report"]
    assert f"{report['successes']}/{report['episodes']}" in html
    assert f"[{report['ci_low']:.3f}, {report['ci_high']:.3f}]" in html
    assert f'href="/api/v1/compositions/{cid}/policy"' in html
    assert ui.client.get(f"/api/v1/compositions/{cid}/policy").status_code == 200


def test_the_grid_picture_draws_the_greedy_action_of_every_cell(ui: UI) -> None:
    from skillbank.compose.validate import greedy_table, policy_product
    from skillbank.runtime import load_policy
    from skillbank.ui.pictures import grid_panels

    cid = ui.data.composition_id
    policy_zip = ui.client.get(f"/api/v1/compositions/{cid}/policy").content
    panels = grid_panels(policy_zip)
    policy = load_policy(policy_zip)
    prod = policy_product(policy.manifest)
    from skillbank.sim.gridworld import GridWorldEnv

    table = greedy_table(policy, prod, GridWorldEnv().exact_model().cell_obs)
    assert [p[2] for p in panels] == [table[:, q].tolist() for q in prod.non_terminal_states()]
    html = page(ui, f"/compositions/{cid}")
    picture = svg_block(html, "grid-policy")
    cells = 80 * len(panels)
    assert picture.count('class="move"') + picture.count('class="stay"') == cells


def test_the_compositions_list_links_each_composition(ui: UI) -> None:
    html = page(ui, "/compositions")
    rows = Elements(html).having("tr", "composition")
    assert [r["data-id"] for r in rows] == [ui.data.composition_id]
    assert "phi1@1 &amp; phi2@1" in html


def test_the_compose_page_offers_the_methods_and_keeps_no_token_in_the_page(ui: UI) -> None:
    from skillbank.methods import METHODS

    html = page(ui, "/compose", params={"formula": "phi1 & phi2"})
    assert all(f'<option value="{m}">' in html for m in METHODS)
    assert 'value="phi1 &amp; phi2"' in html
    # not signed in: no token field, a link to sign in and back; the script keeps no token
    assert 'name="token"' not in html and 'name="csrf-token"' not in html
    assert 'id="write-sign-in" href="/sign-in?next=/compose"' in html
    script = ui.client.get("/ui/static/ui.js").text
    assert "sessionStorage" not in script and "localStorage" not in script
    assert "X-CSRF-Token" in script


def test_the_formula_check_answers_like_the_api(ui: UI) -> None:
    ok = ui.client.get("/ui/check", params={"formula": "phi1 & phi2"})
    assert ok.status_code == 200 and ok.json()["formula"] == "phi1@1 & phi2@1"
    bad = ui.client.get("/ui/check", params={"formula": "phi1 & & phi2"})
    assert bad.status_code == 422
    assert bad.json()["error"]["code"] == "query_syntax_error"
    assert bad.json()["error"]["details"]["column"] == 8
    unknown = ui.client.get("/ui/check", params={"formula": "phi1 & phi3"})
    auth = {"Authorization": f"Bearer {ui.data.token}"}
    posted = ui.client.post("/api/v1/compositions", json={"formula": "phi1 & phi3"}, headers=auth)
    assert unknown.status_code == posted.status_code == 404
    assert unknown.json()["error"] == posted.json()["error"]
    syntax = ui.client.post("/api/v1/compositions", json={"formula": "phi1 & & phi2"}, headers=auth)
    assert syntax.json()["error"] == bad.json()["error"]


def test_pages_need_what_the_api_reads_need(
    ui: UI, tmp_path: Path, demo_bundles: dict[str, Path]
) -> None:
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'closed.db'}",
        allow_anonymous_reads=False,
        workers=0,
        temp_dir=str(tmp_path / "tmp"),
    )
    app = create_app(settings)
    secret, _ = tokens.create_token(app.state.registry.db, ["read"], "reader")
    with TestClient(app, follow_redirects=False) as client:
        assert client.get("/api/v1/skills").status_code == 401
        # a browser (no bearer header) is sent to sign in, and back, not given a bare 401
        html = client.get("/worlds")
        assert html.status_code == 303
        assert html.headers["location"] == "/sign-in?next=%2Fworlds"
        assert client.get("/", headers={"Authorization": f"Bearer {secret}"}).status_code == 200
    app.state.registry.db.dispose()


def test_the_jobs_page_shows_queued_running_with_progress_and_failed_with_reason(
    tmp_path: Path,
) -> None:
    settings = Settings(
        database_url=f"sqlite:///{tmp_path / 'jobs.db'}", workers=0, temp_dir=str(tmp_path / "t")
    )
    app = create_app(settings)
    store = JobStore(app.state.registry.db)
    queued = store.create("composition", {"composition_id": str(uuid.uuid4())})
    running = store.create("validation", {"validation_id": str(uuid.uuid4())})
    failed = store.create("composition", {"composition_id": str(uuid.uuid4())})
    # claims take the oldest queued job first
    assert (claimed := store.claim("w")) is not None and claimed.id == queued.id
    store.heartbeat(queued.id, "w", progress=0.4, message="extracting")
    assert (claimed := store.claim("w")) is not None and claimed.id == running.id
    store.fail(running.id, "boom: the world exploded", "w")
    with TestClient(app) as client:
        html = client.get("/jobs").text
    app.state.registry.db.dispose()
    sections = {
        name: re.search(rf'<section class="jobs-{name}">(.*?)</section>', html, re.S)
        for name in ("running", "queued", "failed")
    }
    assert all(sections.values())
    running_html = sections["running"].group(1)  # type: ignore[union-attr]
    assert queued.id[:8] in running_html and "extracting" in running_html
    assert '<progress max="1" value="0.4">' in running_html
    assert failed.id[:8] in sections["queued"].group(1)  # type: ignore[union-attr]
    failed_html = sections["failed"].group(1)  # type: ignore[union-attr]
    assert running.id[:8] in failed_html and "boom: the world exploded" in failed_html


def test_the_list_pages_many_skills_like_the_api(ui: UI) -> None:
    registry = ui.client.app.state.registry  # type: ignore[attr-defined]
    clone_skills(registry, "phi2", "many_", 130)
    api = ui.client.get("/api/v1/skills", params={"prefix": "many_", "limit": 50}).json()
    assert api["count"] == 130
    first = page(ui, "/", params={"prefix": "many_"})
    names = [r["data-name"] for r in Elements(first).having("tr", "skill")]
    assert names == [s["name"] for s in api["data"]]
    assert "1–50 of 130" in first
    assert 'href="/?prefix=many_&amp;offset=50&amp;limit=50"' in first
    last = page(ui, "/", params={"prefix": "many_", "offset": 100, "limit": 50})
    assert len(Elements(last).having("tr", "skill")) == 30
    assert "101–130 of 130" in last and "next →" not in last
    assert len(Elements(page(ui, "/", params={"limit": 200})).having("tr", "skill")) == 132
    assert page(ui, "/", 422, params={"limit": 201})
    clone = page(ui, "/skills/many_00007")
    assert len(Elements(svg_block(clone, "automaton")).having("g", "state")) == 2


def test_a_skill_whose_versions_are_all_archived_shows_its_newest(ui: UI) -> None:
    auth = {"Authorization": f"Bearer {ui.data.token}"}
    archived = ui.client.delete("/api/v1/skills/many_00003/versions/1", headers=auth)
    assert archived.status_code == 200, archived.text
    assert ui.client.get("/api/v1/skills/many_00003").json()["latest"] is None
    html = page(ui, "/skills/many_00003")
    assert "many_00003" in html and 'status-failed">archived' in html
    listed = page(ui, "/", params={"prefix": "many_00003"})
    assert '<span class="muted">archived</span>' in listed
