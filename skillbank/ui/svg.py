"""A small SVG writer: every piece of text that goes in is escaped here."""

from __future__ import annotations

from xml.sax.saxutils import escape, quoteattr


def shorten(text: str, limit: int) -> str:
    """``text`` cut to ``limit`` characters with an ellipsis."""
    return text if len(text) <= limit else text[: max(1, limit - 1)] + "…"


class Svg:
    """An SVG document built piece by piece (``raw`` takes markup made by project code only)."""

    def __init__(self, width: float, height: float, css_class: str, label: str) -> None:
        self._parts = [
            f'<svg xmlns="http://www.w3.org/2000/svg" class={quoteattr(css_class)} '
            f'viewBox="0 0 {width:.0f} {height:.0f}" width="{width:.0f}" height="{height:.0f}" '
            f'role="img" aria-label={quoteattr(label)}>'
        ]

    def raw(self, markup: str) -> None:
        """Markup written by this package (never text from a request or the database)."""
        self._parts.append(markup)

    def open(self, tag: str) -> None:
        """Open a group (the caller's markup)."""
        self._parts.append(tag)

    def close_group(self) -> None:
        """Close the group opened last."""
        self._parts.append("</g>")

    def title(self, text: str) -> None:
        """A tooltip for the enclosing element."""
        self._parts.append(f"<title>{escape(text)}</title>")

    def text(self, x: float, y: float, text: str, css_class: str, anchor: str = "middle") -> None:
        """Escaped text at ``(x, y)``."""
        self._parts.append(
            f'<text x="{x:.1f}" y="{y:.1f}" class={quoteattr(css_class)} '
            f'text-anchor="{anchor}">{escape(text)}</text>'
        )

    def close(self) -> str:
        """The finished document."""
        return "".join([*self._parts, "</svg>"])
