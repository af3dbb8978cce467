"""The pages in a real browser: Debian's Chromium, headless, driven by Playwright, against a
real ``skillbank serve`` holding the grid demo's skills.

Playwright downloads nothing here: it launches the system's Chromium (``SKILLBANK_CHROMIUM``,
default ``/usr/bin/chromium``). Without it the tests are skipped, except where
``SKILLBANK_REQUIRE_BROWSER`` is set (CI), where they fail. Each page is saved as a screenshot
under ``$SKILLBANK_ARTIFACTS`` (default ``tests/ui/artifacts``).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import quote

import httpx
import pytest
from serving import Server, cli, server_env
from ui_registry import EPISODES, Populated, served_populated

# a real browser against a real `skillbank serve` process: an end-to-end check (make test-e2e)
pytestmark = [pytest.mark.e2e, pytest.mark.xdist_group("ui-browser")]

CHROMIUM = os.environ.get("SKILLBANK_CHROMIUM", "/usr/bin/chromium")
ARTIFACTS = Path(os.environ.get("SKILLBANK_ARTIFACTS") or Path(__file__).parent / "artifacts")


def _unavailable() -> str | None:
    """Why no browser test can run here (None when they can)."""
    if not Path(CHROMIUM).is_file():
        return f"no Chromium at {CHROMIUM} (apt-get install chromium, or set SKILLBANK_CHROMIUM)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return (
            "the playwright package is not installed (pip install playwright; no browser download)"
        )
    return None


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Chromium (the system's), or a skip (a failure in CI) saying why there is none."""
    reason = _unavailable()
    if reason is not None:
        if os.environ.get("SKILLBANK_REQUIRE_BROWSER"):
            pytest.fail(f"browser tests are required here (SKILLBANK_REQUIRE_BROWSER): {reason}")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        yield chromium
        chromium.close()


@pytest.fixture(scope="module")
def served(
    browser: Any, tmp_path_factory: pytest.TempPathFactory, demo_bundles: dict[str, Path]
) -> Iterator[tuple[Server, Populated]]:
    """``skillbank serve`` (one process, one job thread) with the demo's registry."""
    tmp = tmp_path_factory.mktemp("ui-served")
    env = server_env(f"sqlite:///{tmp / 'registry.db'}", workers=1, temp_dir=tmp / "tmp")
    server = Server(env)
    server.start()
    try:
        token = cli(env, "token", "create", "--scope", "write", "--quiet").strip()
        yield server, served_populated(server.url, token, demo_bundles)
    finally:
        server.stop()


@pytest.fixture
def page(browser: Any, served: tuple[Server, Populated]) -> Iterator[Any]:
    """A fresh tab (its own cookies); every request it makes and every error it logs
    are recorded: none may go outside the server, none may be logged."""
    context = browser.new_context(viewport={"width": 1360, "height": 900})
    tab = context.new_page()
    tab.set_default_timeout(30_000)
    requested: list[str] = []
    errors: list[str] = []
    tab.on("request", lambda r: requested.append(r.url))
    tab.on("pageerror", lambda e: errors.append(f"script error: {e}"))
    # script errors and refused loads (a CSP violation among them); answers of 4xx that a test
    # asks for are logged as "Failed to load resource" and are not errors of the page
    tab.on(
        "console",
        lambda m: (
            errors.append(m.text)
            if m.type == "error" and not m.text.startswith("Failed to load resource")
            else None
        ),
    )
    yield tab
    origin = served[0].url
    outside = [u for u in requested if not (u.startswith(origin) or u.startswith("data:"))]
    context.close()
    assert outside == [], "a page loaded something from outside the server"
    assert errors == [], "the page logged errors"


def shot(tab: Any, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    tab.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True)


def test_the_list_shows_the_demo_skills(page: Any, served: tuple[Server, Populated]) -> None:
    server, _ = served
    page.goto(server.url + "/")
    rows = page.locator("tr.skill")
    assert rows.count() == 2
    assert [rows.nth(i).get_attribute("data-name") for i in range(2)] == ["phi1", "phi2"]
    assert "F r & F g" in rows.nth(0).inner_text()
    assert re.search(rf"\d+/{EPISODES} = ", rows.nth(0).inner_text())
    shot(page, "skills")


def test_a_skill_page_shows_its_spec_and_an_automaton_with_its_states(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, data = served
    fspa = httpx.get(f"{server.url}/api/v1/skills/phi1/versions/latest/fspa").json()
    page.goto(server.url + "/skills/phi1")
    assert page.locator("#spec").inner_text() == "F r & F g"
    states = page.locator("svg.automaton g.state")
    assert states.count() == fspa["n_states"] == data.n_states["phi1"]
    assert page.locator("svg.automaton g.state.final").count() == sum(
        s["final"] for s in fspa["states"]
    )
    box = page.locator("svg.automaton").bounding_box()
    assert box is not None and box["width"] > 200 and box["height"] > 100  # drawn, visible
    assert page.locator("svg.plot polyline").count() == 1
    shot(page, "skill")
    page.goto(server.url + "/skills/phi2/versions/1")
    assert page.locator("svg.automaton g.state").count() == data.n_states["phi2"]


#: Screen positions of the faulty character (in the echo of the formula above the caret), of
#: the caret, of the echo's first character and of the text in the box.
_CARET_GEOMETRY = """(column) => {
  const pre = document.getElementById("formula-caret"), text = pre.firstChild;
  const box = document.getElementById("formula"), style = getComputedStyle(box);
  const left = (from) => {
    const range = document.createRange();
    range.setStart(text, from);
    range.setEnd(text, from + 1);
    return range.getBoundingClientRect().left;
  };
  const font = (s) => s.fontFamily + " " + s.fontSize;
  return {
    char: left(column - 1),
    caret: left(text.textContent.lastIndexOf("^")),
    first: left(0),
    box_text: box.getBoundingClientRect().left + parseFloat(style.paddingLeft)
      + parseFloat(style.borderLeftWidth),
    box_font: font(style),
    caret_font: font(getComputedStyle(pre)),
  };
}"""


def _type_formula(page: Any, text: str) -> None:
    page.locator("#formula").fill("")
    page.locator("#formula").press_sequentially(text, delay=10)


def test_a_malformed_formula_shows_its_error_at_its_column(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, _ = served
    page.goto(server.url + "/compose")
    formula = "phi1 & & phi2"
    _type_formula(page, formula)
    status = page.locator("#formula-status.error")
    status.wait_for()
    api = httpx.post(
        f"{server.url}/api/v1/compositions",
        json={"formula": formula},
        headers={"Authorization": f"Bearer {served[1].token}"},
    ).json()["error"]
    column = api["details"]["column"]
    assert column == 8
    assert status.get_attribute("data-column") == str(column)
    assert status.inner_text() == api["message"].split("\n")[0].rstrip(":")
    caret = page.locator("#formula-caret")
    assert caret.is_visible()
    assert caret.inner_text() == formula + "\n" + " " * (column - 1) + "^"
    # and on the screen: the caret under the faulty character, which is where it is in the box
    at = page.evaluate(_CARET_GEOMETRY, column)
    assert abs(at["caret"] - at["char"]) < 1.0, at
    assert abs(at["first"] - at["box_text"]) < 1.5, at
    assert at["box_font"] == at["caret_font"], at
    shot(page, "compose-error")
    _type_formula(page, "phi1 & phi2")  # corrected: the error goes away
    page.locator("#formula-status.ok").wait_for()
    assert not caret.is_visible()


def sign_in(page: Any, url: str, token: str, next_page: str = "/") -> None:
    """Sign the tab in through the sign-in form, which sends it back to ``next_page``."""
    page.goto(f"{url}/sign-in?next={quote(next_page)}")
    page.locator("#token").fill(token)
    page.locator("#sign-in-submit").click()
    page.locator("#signed-in").wait_for()


def test_a_write_without_a_session_shows_the_api_message_and_a_bad_token_signs_no_one_in(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, _ = served
    page.goto(server.url + "/compose")
    assert page.locator("#write-sign-in").is_visible()
    _type_formula(page, "phi1 | phi2")
    page.locator("#formula-status.ok").wait_for()
    page.locator("#submit").click()
    error = page.locator("#submit-error")
    error.wait_for()
    api = httpx.post(f"{server.url}/api/v1/compositions", json={"formula": "phi1 | phi2"})
    assert api.status_code == 401
    assert error.get_attribute("data-status") == "401"
    assert api.json()["error"]["message"] in error.inner_text()
    page.locator("#write-sign-in").click()
    page.wait_for_url(re.compile(r".*/sign-in\?next=/compose$"))
    page.locator("#token").fill("sb_not_a_token")
    page.locator("#sign-in-submit").click()
    page.locator("#sign-in-error").wait_for()
    bad = httpx.get(
        f"{server.url}/api/v1/skills", headers={"Authorization": "Bearer sb_not_a_token"}
    )
    assert bad.json()["error"]["message"] in page.locator("#sign-in-error").inner_text()
    assert page.context.cookies() == []
    shot(page, "sign-in-refused")


def test_composing_from_the_form_ends_on_the_composition_with_policy_and_validation(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, data = served
    sign_in(page, server.url, data.token, "/compose")
    page.wait_for_url(re.compile(r".*/compose$"))
    _type_formula(page, "phi1 & phi2")
    page.locator("#formula-status.ok").wait_for()
    assert "phi1@1 & phi2@1" in page.locator("#formula-status").inner_text()
    page.select_option("#method", "average")  # not composed yet: a new job to follow
    page.locator("#episodes").fill(str(EPISODES))
    shot(page, "compose")
    page.locator("#submit").click()
    page.wait_for_url(re.compile(r".*/compositions/[0-9a-f-]{36}$"), timeout=90_000)
    # the page follows the validation and reloads once it is done
    page.locator("tr.validation[data-status=succeeded]").wait_for(timeout=90_000)
    assert page.locator("svg.grid-policy g.panel").count() == 7
    assert page.locator("svg.automaton g.state").count() == 8
    assert "average" in page.locator("table.operands").inner_text()
    assert page.locator("#policy-download").get_attribute("href", timeout=1000)
    assert re.search(rf"\d+/{EPISODES} = ", page.locator("tr.validation").inner_text())
    # the token is in an HttpOnly, SameSite=Strict cookie: no script of the page can read it
    (cookie,) = page.context.cookies()
    assert (cookie["name"], cookie["value"]) == ("skillbank_session", data.token)
    assert cookie["httpOnly"] and cookie["sameSite"] == "Strict" and cookie["expires"] == -1
    seen = page.evaluate(
        "() => JSON.stringify(sessionStorage) + JSON.stringify(localStorage) + document.cookie"
    )
    assert data.token not in seen
    shot(page, "composition")
    operand = page.locator("table.operands a").first
    operand.click()
    page.wait_for_url(re.compile(r".*/skills/phi1/versions/1$"))


#: A write from the page's own script, with or without the page's CSRF token.
_FETCH_WRITE = """async (withToken) => {
  const meta = document.querySelector('meta[name="csrf-token"]');
  const headers = { "Content-Type": "application/json" };
  if (withToken) headers["X-CSRF-Token"] = meta.content;
  const answer = await fetch("/api/v1/compositions", {
    method: "POST", headers: headers, body: JSON.stringify({ formula: "phi1 | phi2" }),
  });
  return { status: answer.status, body: await answer.json() };
}"""


def test_a_write_by_the_session_needs_the_page_csrf_token(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, data = served
    sign_in(page, server.url, data.token, "/compositions")
    refused = page.evaluate(_FETCH_WRITE, False)
    assert refused["status"] == 403
    assert refused["body"]["error"]["code"] == "csrf_failed"
    accepted = page.evaluate(_FETCH_WRITE, True)
    assert accepted["status"] in (201, 202), accepted


@pytest.fixture(scope="module")
def closed(browser: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str]]:
    """``skillbank serve`` with anonymous reads off (no job worker), and a write token."""
    tmp = tmp_path_factory.mktemp("ui-closed")
    env = server_env(
        f"sqlite:///{tmp / 'registry.db'}",
        workers=0,
        temp_dir=tmp / "tmp",
        allow_anonymous_reads="false",
    )
    server = Server(env)
    server.start()
    try:
        yield server.url, cli(env, "token", "create", "--scope", "write", "--quiet").strip()
    finally:
        server.stop()


def test_with_anonymous_reads_off_a_page_asks_to_sign_in_and_sign_out_ends_it(
    browser: Any, closed: tuple[str, str]
) -> None:
    url, token = closed
    context = browser.new_context(viewport={"width": 1360, "height": 900})
    tab = context.new_page()
    tab.set_default_timeout(30_000)
    errors: list[str] = []
    tab.on("pageerror", lambda e: errors.append(f"script error: {e}"))
    try:
        answer = tab.goto(url + "/jobs")
        assert answer is not None and answer.status == 200
        assert re.search(r"/sign-in\?next=%2Fjobs$", tab.url)
        shot(tab, "sign-in")
        tab.locator("#token").fill(token)
        tab.locator("#sign-in-submit").click()
        tab.wait_for_url(re.compile(r".*/jobs$"))
        assert tab.locator("#signed-in").is_visible()
        tab.goto(url + "/worlds")
        assert tab.locator("#signed-in").is_visible()
        tab.locator("#sign-out button").click()
        tab.wait_for_url(re.compile(r".*/sign-in$"))
        assert context.cookies() == []
        tab.goto(url + "/worlds")
        assert re.search(r"/sign-in\?next=%2Fworlds$", tab.url)
    finally:
        context.close()
    assert errors == []


def test_the_other_pages_and_an_error_page_render(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, data = served
    page.goto(server.url + "/compositions")
    assert page.locator("tr.composition").count() >= 1
    shot(page, "compositions")
    page.goto(server.url + "/jobs")
    assert page.locator("section.jobs-succeeded tr.job").count() >= 3
    shot(page, "jobs")
    page.goto(f"{server.url}/compositions/{data.composition_id}")
    page.locator("svg.grid-policy").wait_for()
    shot(page, "composition-max")
    answer = page.goto(server.url + "/skills/phi3")
    assert answer is not None and answer.status == 404
    api = httpx.get(f"{server.url}/api/v1/skills/phi3").json()["error"]
    assert page.locator(".error-message").inner_text() == api["message"]
    shot(page, "not-found")
    (ARTIFACTS / "pages.json").write_text(
        json.dumps(sorted(p.name for p in ARTIFACTS.glob("*.png")))
    )


def test_the_filter_form_finds_skills_by_tag_and_text(
    page: Any, served: tuple[Server, Populated]
) -> None:
    server, data = served
    put = httpx.put(
        f"{server.url}/api/v1/skills/phi2/tags/team",
        json={"value": "nav"},
        headers={"Authorization": f"Bearer {data.token}"},
    )
    assert put.status_code == 200, put.text
    page.goto(server.url + "/")
    page.locator('form.filters input[name="tag"]').last.fill("team=nav")
    page.locator("form.filters button[type=submit]").click()
    page.wait_for_url(re.compile(r"tag=team%3Dnav"))
    rows = page.locator("tr.skill")
    assert [rows.nth(i).get_attribute("data-name") for i in range(rows.count())] == ["phi2"]
    shot(page, "skills-by-tag")
    page.locator('form.filters input[name="q"]').fill("F r")
    page.locator("form.filters button[type=submit]").click()
    page.wait_for_url(re.compile(r"q=F\+r"))
    assert page.locator("tr.skill").count() == 0  # phi2 is F b: both filters must hold
    page.locator("form.filters a", has_text="clear").click()
    page.wait_for_url(server.url + "/")
    assert page.locator("tr.skill").count() == 2
    page.locator("td.tags a.tag", has_text="team=nav").click()
    page.wait_for_url(re.compile(r"tag=team%3Dnav"))
    assert page.locator("tr.skill").count() == 1


@pytest.mark.pybullet
def test_a_robot_composition_shows_end_effector_paths(
    page: Any, served: tuple[Server, Populated]
) -> None:
    from skillbank.zoo import zoo_entry

    server, data = served
    auth = {"Authorization": f"Bearer {data.token}"}
    with httpx.Client(base_url=server.url, timeout=60) as http:
        with zoo_entry("reach_green").path.open("rb") as f:
            assert http.post("/api/v1/skills", files={"bundle": f}, headers=auth).is_success
        submitted = http.post(
            "/api/v1/compositions",
            json={"formula": "reach_green", "validate": {"episodes": 2}},
            headers=auth,
        ).json()
    cid = submitted["composition"]["id"]
    page.goto(f"{server.url}/compositions/{cid}")  # follows the jobs live, then reloads
    page.locator("tr.validation[data-status=succeeded]").wait_for(timeout=90_000)
    assert page.locator("svg.robot-paths g.episode").count() == 2
    assert page.locator("svg.robot-paths polyline.ee").count() == 2
    shot(page, "composition-robot")
