"""skillbank.ui: the registry's web pages, served by the API's own app beside ``/api/v1``.

Server-rendered (Jinja2 templates, :mod:`skillbank.ui.routes`) with a little script of its
own for the compose form and live progress (``static/ui.js``); nothing is loaded from outside
the server. Automata, curves and policy pictures are SVG drawn by this package
(:mod:`skillbank.ui.diagram`, :mod:`skillbank.ui.plots`, :mod:`skillbank.ui.pictures`).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from skillbank.ui.render import STATIC_PATH

STATIC_DIR = Path(__file__).parent / "static"


def install_ui(app: FastAPI) -> None:
    """Mount the pages, the formula check and the static files on ``app``."""
    from skillbank.ui import check, routes, session  # noqa: PLC0415 (a cycle: the pages import this package)

    app.include_router(routes.router)
    app.include_router(session.router)
    app.include_router(check.router)
    app.mount(STATIC_PATH, StaticFiles(directory=STATIC_DIR), name="ui-static")


__all__ = ["STATIC_DIR", "install_ui"]
