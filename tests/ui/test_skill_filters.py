"""The skills page filters as ``GET /api/v1/skills`` does: tags, text, creator, time,
fingerprints, through its address and its form's fields (empty ones are no filter)."""

from __future__ import annotations

from typing import Any

import pytest
from ui_html import Elements
from ui_registry import UI

pytestmark = pytest.mark.xdist_group("ui-filters")


def _shown(ui: UI, params: Any, status: int = 200) -> tuple[list[str], str]:
    answer = ui.client.get("/", params=params)
    assert answer.status_code == status, answer.text[:2000]
    return [r["data-name"] for r in Elements(answer.text).having("tr", "skill")], answer.text


@pytest.fixture(scope="module")
def tagged(ui: UI) -> UI:
    auth = {"Authorization": f"Bearer {ui.data.token}"}
    for name, key, value in (("phi1", "team", "arm"), ("phi2", "team", "nav")):
        put = ui.client.put(
            f"/api/v1/skills/{name}/tags/{key}", json={"value": value}, headers=auth
        )
        assert put.status_code == 200, put.text
    put = ui.client.put(
        "/api/v1/skills/phi2/versions/1/tags/stage", json={"value": "prod"}, headers=auth
    )
    assert put.status_code == 200, put.text
    return ui


def test_the_list_filters_like_the_api(tagged: UI) -> None:
    phi1 = tagged.client.get("/api/v1/skills/phi1/versions/1").json()
    for query, expected in (
        ({"tag": "team=arm"}, ["phi1"]),
        ({"tag": ["team=nav", "stage=prod"]}, ["phi2"]),
        ({"tag": ["team=arm", "stage=prod"]}, []),
        ({"q": "F B"}, ["phi2"]),
        ({"q": "phi"}, ["phi1", "phi2"]),
        ({"creator": "ui-tests"}, ["phi1", "phi2"]),
        ({"creator": "someone"}, []),
        ({"fingerprint": phi1["fingerprint"]}, ["phi1"]),
        ({"world_fingerprint": phi1["world_fingerprint"]}, ["phi1", "phi2"]),
        ({"created_after": "2000-01-01", "created_before": "2999-01-01"}, ["phi1", "phi2"]),
        ({"created_after": "2999-01-01"}, []),
    ):
        shown, _ = _shown(tagged, query)
        api = tagged.client.get("/api/v1/skills", params=query).json()
        assert shown == expected == [s["name"] for s in api["data"]], query


def test_the_form_sends_every_field_and_empty_ones_filter_nothing(tagged: UI) -> None:
    form = {
        "prefix": "", "q": "", "world": "", "predicate": "", "tag": ["team=nav", ""],
        "creator": "", "created_after": "", "created_before": "",
    }  # fmt: skip
    shown, html = _shown(tagged, form)
    assert shown == ["phi2"]
    inputs = [(a.get("name"), a.get("value")) for t, a in Elements(html).tags if t == "input"]
    assert ("tag", "team=nav") in inputs and ("tag", "") in inputs  # kept, and one more to add
    assert '<a href="/">clear</a>' in html
    shown, html = _shown(tagged, {k: v for k, v in form.items() if k != "tag"})
    assert shown == ["phi1", "phi2"] and '<a href="/">clear</a>' not in html


def test_the_list_shows_each_skills_tags(tagged: UI) -> None:
    _, html = _shown(tagged, {})
    assert '<a class="tag" href="/?tag=team%3Darm">team=arm</a>' in html
    assert '<a class="tag" href="/?tag=team%3Dnav">team=nav</a>' in html


@pytest.mark.parametrize(
    ("query", "says"),
    [
        ({"tag": "team"}, "write it KEY=VALUE"),
        ({"tag": "team=two words"}, "invalid tag value"),
        ({"created_after": "last week"}, "invalid created after"),
        ({"fingerprint": "abc"}, "invalid language fingerprint"),
        ({"q": "x" * 201}, "invalid text"),
    ],
)
def test_a_filter_the_api_would_refuse_is_a_422_page(
    tagged: UI, query: dict[str, Any], says: str
) -> None:
    _, html = _shown(tagged, query, 422)
    assert says in html


def test_a_skill_page_shows_the_skills_and_the_versions_tags(tagged: UI) -> None:
    answer = tagged.client.get("/skills/phi2")
    assert answer.status_code == 200
    assert '<a class="tag" href="/?tag=team%3Dnav">team=nav</a>' in answer.text
    assert 'href="/?tag=stage%3Dprod">stage=prod (v1)</a>' in answer.text
