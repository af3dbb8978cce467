"""The interactive API documentation, served entirely from the installed packages.

FastAPI's default documentation page loads Swagger UI's script and style sheet from a CDN, so
it is blank on a machine without internet access. Here the page refers only to this server:
the Swagger UI assets come from the ``fastapi-swagger`` distribution (the files, not its
plugin) and are served under ``/api/v1/docs/assets``. ``/docs`` redirects to the page.
"""

from __future__ import annotations

from importlib import resources
from typing import Final

from fastapi import FastAPI, HTTPException
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse

_ASSETS: Final = {
    "swagger-ui-bundle.js": "text/javascript; charset=utf-8",
    "swagger-ui.css": "text/css; charset=utf-8",
    "favicon-32x32.png": "image/png",
}


def _asset_path(name: str) -> str:
    if name not in _ASSETS:
        raise HTTPException(status_code=404, detail=f"no documentation asset {name!r}")
    return str(resources.files("fastapi_swagger") / "resources" / name)


def install_docs(app: FastAPI, prefix: str) -> None:
    """Serve the documentation page at ``{prefix}/docs``, its assets, and a ``/docs`` redirect."""
    docs_url = f"{prefix}/docs"
    assets = f"{docs_url}/assets"

    @app.get(docs_url, include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or f"{prefix}/openapi.json",
            title=f"{app.title} API",
            swagger_js_url=f"{assets}/swagger-ui-bundle.js",
            swagger_css_url=f"{assets}/swagger-ui.css",
            swagger_favicon_url=f"{assets}/favicon-32x32.png",
        )

    @app.get(f"{assets}/{{name}}", include_in_schema=False)
    def swagger_asset(name: str) -> FileResponse:
        return FileResponse(
            _asset_path(name),
            media_type=_ASSETS[name],
            headers={"Cache-Control": "public, max-age=86400"},
        )

    @app.get("/docs", include_in_schema=False)
    def docs_redirect() -> RedirectResponse:
        return RedirectResponse(docs_url, status_code=308)
