"""The browser's session: signing in keeps the token in an HttpOnly, SameSite=Strict cookie that
the API accepts beside the bearer header; every write the cookie authenticates needs the
session's CSRF token; signing out clears it. Anonymous reads are off here, as where a browser
needs to sign in at all."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.api.session import CSRF_HEADER, SESSION_COOKIE, csrf_token
from skillbank.config import Settings
from skillbank.registry import Database, migrate, tokens
from skillbank.skills.bundle import SkillBundle, save_bundle

V1 = "/api/v1"


@pytest.fixture
def closed_app(api_settings: Settings) -> Iterator[FastAPI]:
    """The app with anonymous reads off."""
    settings = api_settings.model_copy(update={"allow_anonymous_reads": False})
    if not settings.database_url.startswith("sqlite"):
        db = Database(settings.database_url)
        migrate.upgrade(db)
        db.dispose()
    application = create_app(settings)
    yield application
    application.state.registry.db.dispose()


@pytest.fixture
def browser(closed_app: FastAPI) -> Iterator[TestClient]:
    """A client that keeps cookies, as a browser does (and sends no bearer header)."""
    with TestClient(closed_app, follow_redirects=False) as client:
        yield client


@pytest.fixture
def writer(closed_app: FastAPI) -> str:
    """A token with scope write."""
    return tokens.create_token(closed_app.state.registry.db, ["read", "write"], "alice")[0]


def sign_in(browser: TestClient, secret: str, next_page: str = "/") -> Any:
    return browser.post("/sign-in", data={"token": secret, "next": next_page})


def bundle_zip(tmp_path: Path, factory: Callable[..., SkillBundle], name: str) -> bytes:
    path = tmp_path / f"{name}.zip"
    save_bundle(factory(name=name), path)
    return path.read_bytes()


def test_signing_in_sets_an_httponly_strict_cookie_that_reads_accept(
    browser: TestClient, writer: str
) -> None:
    assert browser.get(f"{V1}/skills").status_code == 401
    answer = sign_in(browser, writer, "/compositions?offset=0")
    assert answer.status_code == 303
    assert answer.headers["location"] == "/compositions?offset=0"
    cookie = answer.headers["set-cookie"]
    assert cookie.startswith(f"{SESSION_COOKIE}={writer};")
    attributes = {a.strip().lower() for a in cookie.split(";")[1:]}
    assert {"httponly", "samesite=strict", "path=/"} <= attributes
    assert not any(
        a.startswith(("expires", "max-age")) for a in attributes
    )  # ends with the browser
    assert browser.get(f"{V1}/skills").status_code == 200
    page = browser.get("/compositions")
    assert page.status_code == 200
    meta = re.search(r'<meta name="csrf-token" content="([0-9a-f]{64})">', page.text)
    assert meta is not None and meta.group(1) == csrf_token(writer)
    assert writer not in page.text  # the page never shows the token itself
    assert 'id="signed-in"' in page.text and "alice" in page.text


def test_a_write_by_cookie_needs_the_session_csrf_token(
    browser: TestClient,
    writer: str,
    tmp_path: Path,
    bundle_factory: Callable[..., SkillBundle],
    error_of: Callable[[Any], dict[str, Any]],
) -> None:
    sign_in(browser, writer)
    data = bundle_zip(tmp_path, bundle_factory, "reach_b")
    missing = browser.post(f"{V1}/skills", files={"bundle": ("b.zip", data)})
    assert missing.status_code == 403
    error = error_of(missing)
    assert error["code"] == "csrf_failed"
    assert CSRF_HEADER in error["message"] and "Bearer" in error["message"]
    wrong = browser.post(
        f"{V1}/skills", files={"bundle": ("b.zip", data)}, headers={CSRF_HEADER: "0" * 64}
    )
    assert wrong.status_code == 403
    assert error_of(wrong)["code"] == "csrf_failed"
    assert "does not match this session" in error_of(wrong)["message"]
    other = tokens.create_token(browser.app.state.registry.db, ["write"], "bob")[0]  # type: ignore[attr-defined]
    stolen = browser.post(
        f"{V1}/compositions", json={"formula": "reach_b"}, headers={CSRF_HEADER: csrf_token(other)}
    )
    assert stolen.status_code == 403  # another session's CSRF token is no token of this one
    assert browser.get(f"{V1}/skills/reach_b").status_code == 404  # nothing was stored
    right = browser.post(
        f"{V1}/skills", files={"bundle": ("b.zip", data)}, headers={CSRF_HEADER: csrf_token(writer)}
    )
    assert right.status_code == 201, right.text
    assert right.json()["created_by"] == "alice"
    composed = browser.post(
        f"{V1}/compositions", json={"formula": "reach_b"}, headers={CSRF_HEADER: csrf_token(writer)}
    )
    assert composed.status_code in (201, 202), composed.text


def test_a_bearer_header_needs_no_csrf_token_and_wins_over_the_cookie(
    browser: TestClient,
    writer: str,
    tmp_path: Path,
    bundle_factory: Callable[..., SkillBundle],
    error_of: Callable[[Any], dict[str, Any]],
) -> None:
    reader = tokens.create_token(browser.app.state.registry.db, ["read"], "reader")[0]  # type: ignore[attr-defined]
    sign_in(browser, reader)
    data = bundle_zip(tmp_path, bundle_factory, "reach_b")
    bearer = {"Authorization": f"Bearer {writer}"}
    answer = browser.post(f"{V1}/skills", files={"bundle": ("b.zip", data)}, headers=bearer)
    assert answer.status_code == 201
    assert answer.json()["created_by"] == "alice"  # the header's token, not the session's
    # the session's own token lacks the scope: refused as any token would be
    by_cookie = browser.post(
        f"{V1}/compositions", json={"formula": "reach_b"}, headers={CSRF_HEADER: csrf_token(reader)}
    )
    assert by_cookie.status_code == 403 and error_of(by_cookie)["code"] == "forbidden"


def test_signing_out_clears_the_cookie_and_needs_the_csrf_token(
    browser: TestClient, writer: str, error_of: Callable[[Any], dict[str, Any]]
) -> None:
    sign_in(browser, writer)
    refused = browser.post("/sign-out", data={"csrf_token": "nope"})
    assert refused.status_code == 403
    assert "does not match" in refused.text
    assert browser.get(f"{V1}/skills").status_code == 200  # still signed in
    answer = browser.post("/sign-out", data={"csrf_token": csrf_token(writer)})
    assert answer.status_code == 303 and answer.headers["location"] == "/sign-in"
    cleared = answer.headers["set-cookie"]
    assert cleared.startswith(f"{SESSION_COOKIE}=") and "Max-Age=0" in cleared
    assert SESSION_COOKIE not in browser.cookies
    assert browser.get(f"{V1}/skills").status_code == 401
    assert browser.get("/").status_code == 303


def test_a_revoked_token_ends_the_session(
    browser: TestClient, writer: str, error_of: Callable[[Any], dict[str, Any]]
) -> None:
    sign_in(browser, writer)
    db = browser.app.state.registry.db  # type: ignore[attr-defined]
    (info,) = [t for t in tokens.list_tokens(db) if t.name == "alice"]
    tokens.revoke_token(db, info.id)
    api = browser.get(f"{V1}/skills")
    assert api.status_code == 401 and "revoked" in error_of(api)["message"]
    page = browser.get("/jobs")
    assert page.status_code == 303
    assert page.headers["location"] == "/sign-in?next=%2Fjobs&ended=1"
    assert "Max-Age=0" in page.headers["set-cookie"]  # the dead session's cookie goes


def test_pages_send_a_browser_to_sign_in_and_back(browser: TestClient, writer: str) -> None:
    answer = browser.get("/compose?formula=phi1")
    assert answer.status_code == 303
    assert answer.headers["location"] == "/sign-in?next=%2Fcompose%3Fformula%3Dphi1"
    form = browser.get(answer.headers["location"])
    assert form.status_code == 200
    assert 'name="next" value="/compose?formula=phi1"' in form.text
    assert 'type="password"' in form.text
    # a bearer header that is wrong still gets the API's 401, as a page
    bad = browser.get("/compose", headers={"Authorization": "Bearer sbk_wrong"})
    assert bad.status_code == 401 and "invalid or revoked token" in bad.text
    back = sign_in(browser, writer, "/compose?formula=phi1")
    assert back.headers["location"] == "/compose?formula=phi1"
    assert browser.get("/compose?formula=phi1").status_code == 200


def test_sign_in_refuses_bad_tokens_other_sites_and_redirects_off_site(
    browser: TestClient, writer: str
) -> None:
    bad = sign_in(browser, "sbk_not_a_token")
    assert bad.status_code == 401
    assert "invalid or revoked token" in bad.text
    assert "set-cookie" not in bad.headers
    empty = sign_in(browser, "  ")
    assert empty.status_code == 401 and "set-cookie" not in empty.headers
    posted_elsewhere = browser.post(
        "/sign-in",
        data={"token": writer, "next": "/"},
        headers={"Origin": "https://evil.example"},
    )
    assert posted_elsewhere.status_code == 403 and "set-cookie" not in posted_elsewhere.headers
    cross = browser.post(
        "/sign-in", data={"token": writer, "next": "/"}, headers={"Sec-Fetch-Site": "cross-site"}
    )
    assert cross.status_code == 403 and "set-cookie" not in cross.headers
    for target in ("//evil.example/", "https://evil.example/", "/\\evil.example", "jobs"):
        answer = sign_in(browser, writer, target)
        assert answer.status_code == 303 and answer.headers["location"] == "/", target
    same = browser.post(
        "/sign-in",
        data={"token": writer, "next": "/jobs"},
        headers={"Origin": "http://testserver", "Sec-Fetch-Site": "same-origin"},
    )
    assert same.status_code == 303 and same.headers["location"] == "/jobs"
