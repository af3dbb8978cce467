"""The template environment (Jinja2, autoescaped) and the filters the templates use."""

from __future__ import annotations

import functools
import math
from datetime import datetime
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape
from markupsafe import Markup

import skillbank
from skillbank.api.deps import TOKEN_KEY
from skillbank.api.session import CSRF_FIELD, CSRF_KEY

#: Where the UI's own static files are served (its style sheet and script).
STATIC_PATH = "/ui/static"
#: Pages may load their style sheet, script and data only from this server (the browser
#: enforces it): the UI works offline, and nothing injected could call elsewhere.
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'"
)
API_PREFIX = "/api/v1"


def _when(value: datetime | None) -> str:
    return "-" if value is None else value.strftime("%Y-%m-%d %H:%M:%S UTC")


def _number(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "-"
    return f"{value:.{digits}f}" if isinstance(value, float) else f"{value:,}"


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.0f}%"


def _svg(markup: str | None) -> Markup:
    """SVG written by :mod:`skillbank.ui.svg` (which escapes every text it puts in)."""
    return Markup(markup or "")


@functools.cache
def environment() -> Environment:
    """The environment of ``skillbank/ui/templates`` (built once)."""
    env = Environment(
        loader=PackageLoader("skillbank.ui", "templates"),
        autoescape=select_autoescape(["html"]),
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters.update(when=_when, number=_number, percent=_percent, svg=_svg)
    env.globals.update(
        static=STATIC_PATH,
        api=API_PREFIX,
        csrf_field=CSRF_FIELD,
        version=getattr(skillbank, "__version__", "0"),
    )
    return env


def _session(request: Request) -> dict[str, str] | None:
    """Who the page's browser is signed in as and its CSRF token (``None``: not signed in by
    the session cookie); the pages' script sends the token with every write."""
    csrf = request.scope.get(CSRF_KEY)
    if csrf is None:
        return None
    token = request.scope.get(TOKEN_KEY)
    name = "" if token is None else (token.name or f"token {token.id}")
    return {"name": name, "csrf": csrf}


def render_page(
    request: Request,
    template: str,
    *,
    status: int = 200,
    headers: dict[str, str] | None = None,
    **context: Any,
) -> HTMLResponse:
    """``template`` rendered with ``context`` as an HTML answer."""
    context.setdefault("session", _session(request))
    html = environment().get_template(template).render(path=request.url.path, **context)
    answer = HTMLResponse(html, status_code=status, headers=headers)
    answer.headers["Content-Security-Policy"] = CONTENT_SECURITY_POLICY
    return answer
