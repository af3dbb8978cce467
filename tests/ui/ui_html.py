"""Reading the pages in tests: their start tags, and the SVG drawings in them."""

from __future__ import annotations

import re
from html.parser import HTMLParser


class Elements(HTMLParser):
    """Start tags with their attributes, in document order (what the tests count)."""

    def __init__(self, html: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str]]] = []
        self.feed(html)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, {k: v or "" for k, v in attrs}))

    def having(self, tag: str, css_class: str) -> list[dict[str, str]]:
        return [a for t, a in self.tags if t == tag and css_class in a.get("class", "").split()]

    def tags_with_href(self, prefix: str) -> list[dict[str, str]]:
        return [a for t, a in self.tags if t == "a" and a.get("href", "").startswith(prefix)]


def svg_block(html: str, css_class: str) -> str:
    """The first ``<svg>`` of ``css_class`` (the test fails without one)."""
    match = re.search(rf'<svg [^>]*class="[^"]*\b{css_class}\b[^"]*".*?</svg>', html, re.S)
    assert match is not None, f"no svg.{css_class}"
    return match.group(0)
