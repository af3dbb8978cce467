"""Tags on skills and versions (set, replace, remove, shown in every read) and the skill
search's filters, through HTTP on SQLite and PostgreSQL."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from skillbank.registry.tags import MAX_TAGS
from skillbank.skills.bundle import save_bundle

V1 = "/api/v1"
GRID = "skillbank/GridWorld-v0"


def _register(
    client: TestClient, tmp_path: Path, bundle_factory: Any, headers: dict[str, str], **kw: Any
) -> dict[str, Any]:
    path = tmp_path / f"{kw['name']}-{kw.get('seed', 0)}.zip"
    save_bundle(bundle_factory(**kw), path)
    with open(path, "rb") as fh:
        answer = client.post(
            f"{V1}/skills", files={"bundle": ("b.zip", fh, "application/zip")}, headers=headers
        )
    assert answer.status_code == 201, answer.text
    body: dict[str, Any] = answer.json()
    return body


def _names(client: TestClient, **params: Any) -> list[str]:
    answer = client.get(f"{V1}/skills", params=params)
    assert answer.status_code == 200, answer.text
    page = answer.json()
    assert page["count"] >= len(page["data"])
    return [s["name"] for s in page["data"]]


def test_tags_are_set_replaced_shown_in_every_read_and_removed(
    client: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
) -> None:
    write = auth["write"]
    _register(client, tmp_path, bundle_factory, write, name="reach_b", spec="F b")
    _register(client, tmp_path, bundle_factory, write, name="reach_b", spec="F b", seed=1)
    url = f"{V1}/skills/reach_b/tags/team"
    assert error_of(client.put(url, json={"value": "arm"}))["code"] == "unauthorized"
    assert error_of(client.put(url, json={"value": "arm"}, headers=auth["read"]))["code"] == (
        "forbidden"
    )
    assert client.delete(url, headers=auth["read"]).status_code == 403
    put = client.put(url, json={"value": "arm"}, headers=write)
    assert put.status_code == 200, put.text
    assert put.json()["tags"] == {"team": "arm"}
    client.put(f"{V1}/skills/reach_b/tags/stage", json={"value": "beta"}, headers=write)
    replaced = client.put(url, json={"value": "vision"}, headers=write).json()
    assert replaced["tags"] == {"stage": "beta", "team": "vision"}

    version_url = f"{V1}/skills/reach_b/versions/1/tags/reviewed.by"
    tagged = client.put(version_url, json={"value": "ci@lab"}, headers=write)
    assert tagged.status_code == 200, tagged.text
    assert (tagged.json()["version"], tagged.json()["tags"]) == (1, {"reviewed.by": "ci@lab"})
    latest = f"{V1}/skills/reach_b/versions/latest/tags/seed"
    assert client.put(latest, json={"value": "1"}, headers=write).json()["version"] == 2

    # every read shows them: the skill, each version, the list's items
    assert client.get(f"{V1}/skills/reach_b").json()["tags"] == {"stage": "beta", "team": "vision"}
    assert client.get(f"{V1}/skills/reach_b/versions/1").json()["tags"] == {"reviewed.by": "ci@lab"}
    assert client.get(f"{V1}/skills/reach_b/versions/2").json()["tags"] == {"seed": "1"}
    (item,) = client.get(f"{V1}/skills").json()["data"]
    assert item["tags"] == {"stage": "beta", "team": "vision"}

    removed = client.delete(url, headers=write)
    assert removed.status_code == 200 and removed.json()["tags"] == {"stage": "beta"}
    missing = client.delete(url, headers=write)
    assert missing.status_code == 404
    assert "no tag 'team'" in error_of(missing)["message"]
    typo = error_of(client.delete(f"{V1}/skills/reach_b/tags/stag", headers=write))
    assert typo["details"]["close_matches"] == ["stage"]
    gone = client.delete(version_url, headers=write).json()
    assert gone["tags"] == {}
    assert client.get(f"{V1}/skills/reach_b/versions/1").json()["tags"] == {}
    nobody = client.put(f"{V1}/skills/nobody/tags/team", json={"value": "x"}, headers=write)
    assert error_of(nobody)["code"] == "skill_not_found"
    no_version = client.put(
        f"{V1}/skills/reach_b/versions/9/tags/k", json={"value": "x"}, headers=write
    )
    assert no_version.status_code == 404


@pytest.mark.parametrize(
    ("key", "body", "says"),
    [
        ("9lives", {"value": "x"}, "invalid tag key '9lives'"),
        ("a b", {"value": "x"}, "invalid tag key 'a b'"),
        ("k" * 65, {"value": "x"}, "64 characters at most"),
        ("k=v", {"value": "x"}, "invalid tag key 'k=v'"),
        ("team", {"value": "two words"}, "no spaces"),
        ("team", {"value": "a=b"}, "invalid tag value 'a=b'"),
        ("team", {"value": "tab\there"}, "invalid tag value"),
        ("team", {"value": ""}, "value"),
        ("team", {"value": "v" * 257}, "value"),
        ("team", {}, "value"),
    ],
)
def test_bad_tags_are_422_saying_why(
    client: TestClient,
    auth: dict[str, dict[str, str]],
    bundle_factory: Any,
    tmp_path: Path,
    error_of: Any,
    key: str,
    body: dict[str, Any],
    says: str,
) -> None:
    _register(client, tmp_path, bundle_factory, auth["write"], name="reach_b")
    for url in (f"{V1}/skills/reach_b/tags/{key}", f"{V1}/skills/reach_b/versions/1/tags/{key}"):
        answer = client.put(url, json=body, headers=auth["write"])
        assert answer.status_code == 422, answer.text
        assert says in error_of(answer)["message"]
    assert client.get(f"{V1}/skills/reach_b").json()["tags"] == {}


def test_a_skill_holds_at_most_max_tags(
    client: TestClient, auth: dict[str, dict[str, str]], bundle_factory: Any, tmp_path: Path
) -> None:
    _register(client, tmp_path, bundle_factory, auth["write"], name="reach_b")
    for i in range(MAX_TAGS):
        put = client.put(
            f"{V1}/skills/reach_b/tags/k{i}", json={"value": "v"}, headers=auth["write"]
        )
        assert put.status_code == 200, put.text
    over = client.put(
        f"{V1}/skills/reach_b/tags/one_more", json={"value": "v"}, headers=auth["write"]
    )
    assert over.status_code == 422 and f"{MAX_TAGS} tags" in over.text
    # replacing a tag it holds is not one more
    same = client.put(f"{V1}/skills/reach_b/tags/k0", json={"value": "w"}, headers=auth["write"])
    assert same.status_code == 200 and same.json()["tags"]["k0"] == "w"


@pytest.fixture
def catalog(
    client: TestClient, auth: dict[str, dict[str, str]], bundle_factory: Any, tmp_path: Path
) -> dict[str, dict[str, Any]]:
    """Four skills: tags on skills and on a version, two creators, specs over r, g, b."""
    w, a = auth["write"], auth["admin"]
    made = {
        "reach_b": _register(client, tmp_path, bundle_factory, w, name="reach_b", spec="F b"),
        "reach_r": _register(client, tmp_path, bundle_factory, a, name="reach_r", spec="F r"),
        "visit_rg": _register(
            client, tmp_path, bundle_factory, w, name="visit_rg", spec="F r & F g"
        ),
        "Blue_first": _register(client, tmp_path, bundle_factory, a, name="Blue_first", spec="F b"),
    }
    for name, key, value in (
        ("reach_b", "team", "arm"),
        ("reach_b", "stage", "prod"),
        ("reach_r", "team", "arm"),
        ("visit_rg", "team", "nav"),
    ):
        put = client.put(f"{V1}/skills/{name}/tags/{key}", json={"value": value}, headers=w)
        assert put.status_code == 200, put.text
    # a tag on a version finds its skill too
    put = client.put(
        f"{V1}/skills/reach_r/versions/1/tags/stage", json={"value": "prod"}, headers=w
    )
    assert put.status_code == 200, put.text
    return made


def test_the_search_filters_by_tags_all_of_which_must_hold(
    client: TestClient, catalog: dict[str, dict[str, Any]]
) -> None:
    assert _names(client, tag="team=arm") == ["reach_b", "reach_r"]
    assert _names(client, tag=["team=arm", "stage=prod"]) == ["reach_b", "reach_r"]
    assert _names(client, tag=["team=nav", "stage=prod"]) == []
    assert _names(client, tag="team=nav") == ["visit_rg"]
    assert _names(client, tag="stage=prod", world=GRID) == ["reach_b", "reach_r"]
    assert _names(client, tag="team=arm", prefix="reach_r") == ["reach_r"]
    assert _names(client, tag="team=ARM") == []  # values are compared exactly


def test_the_search_filters_by_fingerprints_creator_time_and_text(
    client: TestClient, catalog: dict[str, dict[str, Any]]
) -> None:
    fb = catalog["reach_b"]["fingerprint"]
    assert fb == catalog["Blue_first"]["fingerprint"] != catalog["reach_r"]["fingerprint"]
    assert _names(client, fingerprint=fb) == ["Blue_first", "reach_b"]
    world_fp = catalog["reach_b"]["world_fingerprint"]
    assert _names(client, world_fingerprint=world_fp) == sorted(catalog)
    assert _names(client, world_fingerprint="0" * 64) == []
    assert _names(client, creator="admin-token") == ["Blue_first", "reach_r"]
    assert _names(client, creator="write-token", tag="team=arm") == ["reach_b"]
    created = {n: client.get(f"{V1}/skills/{n}").json()["created_at"] for n in catalog}
    third = sorted(created.values())[2]
    later = sorted(n for n, t in created.items() if t >= third)
    assert _names(client, created_after=third) == later
    assert _names(client, created_before=third) == sorted(set(catalog) - set(later))
    assert _names(client, created_after="2999-01-01T00:00:00+00:00") == []
    assert _names(client, created_before="2000-01-01T00:00:00Z") == []
    # text in the name or the spec, any case
    assert _names(client, q="BLUE") == ["Blue_first"]
    assert _names(client, q="f r") == ["reach_r", "visit_rg"]
    assert _names(client, q="_") == sorted(catalog)  # LIKE's wildcard is matched as itself
    assert _names(client, q="%") == []


def test_the_search_pages_in_a_stable_order(
    client: TestClient, catalog: dict[str, dict[str, Any]]
) -> None:
    everything = _names(client, limit=200)
    assert everything == sorted(catalog)
    paged = [n for offset in range(4) for n in _names(client, offset=offset, limit=1)]
    assert paged == everything
    page = client.get(f"{V1}/skills", params={"tag": "team=arm", "limit": 1, "offset": 1}).json()
    assert (page["count"], [s["name"] for s in page["data"]]) == (2, ["reach_r"])
    beyond = client.get(f"{V1}/skills", params={"tag": "team=arm", "offset": 5}).json()
    assert beyond == {"data": [], "count": 2}


@pytest.mark.parametrize(
    ("params", "says"),
    [
        ({"tag": "team"}, "write it KEY=VALUE"),
        ({"tag": "9=x"}, "invalid tag key"),
        ({"tag": "team=two words"}, "invalid tag value"),
        ({"fingerprint": "abc"}, "fingerprint"),
        ({"world_fingerprint": "Z" * 64}, "world_fingerprint"),
        ({"created_after": "yesterday"}, "created_after"),
        ({"q": ""}, "q"),
        ({"q": "x" * 201}, "q"),
        ({"tag": [f"k{i}=v" for i in range(17)]}, "tag"),
        ({"tag": "team=arm", "world": GRID, "equivalent_to": "F b"}, "search by meaning"),
    ],
)
def test_bad_search_filters_are_422_saying_why(
    client: TestClient,
    catalog: dict[str, dict[str, Any]],
    error_of: Any,
    params: dict[str, Any],
    says: str,
) -> None:
    answer = client.get(f"{V1}/skills", params=params)
    assert answer.status_code == 422, answer.text
    assert says in error_of(answer)["message"]
