"""The model card page: the card the API serves, with the automaton and curve drawn."""

from __future__ import annotations

from markupsafe import escape
from ui_registry import UI

from skillbank.registry.card import version_card


def test_the_card_page_shows_the_served_markdown_and_drawings(ui: UI) -> None:
    answer = ui.client.get("/skills/phi1/versions/1/card")
    assert answer.status_code == 200 and answer.headers["content-type"].startswith("text/html")
    html = answer.text
    served = ui.client.get("/api/v1/skills/phi1/versions/1/card").text
    assert str(escape(served)) in html
    registry = ui.client.app.state.registry  # type: ignore[attr-defined]
    assert served == version_card(registry, "phi1", 1)
    assert 'href="/api/v1/skills/phi1/versions/1/card" download="README.md"' in html
    assert "<svg" in html  # the automaton is drawn
    assert "The bundle's manifest gives no description." in html
    version_page = ui.client.get("/skills/phi1/versions/1").text
    assert 'href="/skills/phi1/versions/1/card"' in version_page


def test_a_missing_version_has_an_error_page(ui: UI) -> None:
    answer = ui.client.get("/skills/phi1/versions/99/card")
    assert answer.status_code == 404 and "text/html" in answer.headers["content-type"]
