"""The FastAPI application: ``create_app(settings)``."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI

import skillbank
from skillbank.api import session
from skillbank.api.docs import install_docs
from skillbank.api.errors import install_error_handlers
from skillbank.api.executor import executor_lifespan
from skillbank.api.guard import RequestGuard
from skillbank.api.routes import routers
from skillbank.api.waiting import JobEvents
from skillbank.config import Settings
from skillbank.errors import DatabaseError
from skillbank.registry import Registry, migrate
from skillbank.ui import install_ui

logger = logging.getLogger(__name__)

API_PREFIX = "/api/v1"


def prepare_database(registry: Registry) -> None:
    """Bring the schema to head on SQLite; on PostgreSQL refuse a schema not at head.

    The embedded SQLite database belongs to this process, so upgrading it is safe; a shared
    PostgreSQL database is migrated deliberately by an operator.
    """
    db = registry.db
    db.ping()
    if db.is_sqlite:
        if not migrate.is_at_head(db):
            logger.info("upgrading SQLite schema to head")
            migrate.upgrade(db)
        return
    current, head = migrate.current_revision(db), migrate.head_revision()
    if current != head:
        raise DatabaseError(
            f"the database schema is at {current or 'nothing (empty database)'}, "
            f"not at head {head}; run `skillbank db upgrade` (with SKILLBANK_DATABASE_URL set) "
            "before `skillbank serve`",
            current=current,
            head=head,
        )


def _document_security(app: FastAPI, settings: Settings) -> None:
    """Document how requests authenticate: a bearer token, or a browser's session cookie
    (whose writes carry the CSRF header); and, when anonymous reads are on, GET and HEAD
    operations as usable without either.

    OpenAPI spells "optional" authentication as an extra, empty security requirement, and
    "either" as two requirements.
    """

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = FastAPI.openapi(app)
            schemes = schema.setdefault("components", {}).setdefault("securitySchemes", {})
            schemes["session"] = {
                "type": "apiKey",
                "in": "cookie",
                "name": session.SESSION_COOKIE,
                "description": (
                    "A browser's session, set by signing in at /sign-in (HttpOnly, "
                    "SameSite=Strict). A request it authenticates with any method but GET, "
                    f"HEAD and OPTIONS must carry the session's CSRF token in the "
                    f"{session.CSRF_HEADER} header (the pages hold it in a meta tag); a "
                    "request with a bearer token needs none, and its bearer token wins."
                ),
            }
            for item in schema.get("paths", {}).values():
                for method, operation in item.items():
                    security = operation.get("security") if isinstance(operation, dict) else None
                    if not security:
                        continue
                    if {"session": []} not in security:
                        security.append({"session": []})
                    anonymous = settings.allow_anonymous_reads and method in ("get", "head")
                    if anonymous and {} not in security:
                        security.append({})
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def create_app(settings: Settings, registry: Registry | None = None) -> FastAPI:
    """The API app for ``settings`` (a registry may be passed to share a database)."""
    registry = registry or Registry.from_settings(settings)
    prepare_database(registry)
    registry.scratch.clean()  # temporary files of servers killed before they removed them
    app = FastAPI(
        title="skillbank",
        version=getattr(skillbank, "__version__", "0"),
        summary="A registry of robot-learning skills specified in TLTL",
        openapi_url=f"{API_PREFIX}/openapi.json",
        docs_url=None,
        redoc_url=None,
        lifespan=executor_lifespan,
    )
    app.state.settings = settings
    app.state.registry = registry
    app.state.job_events = JobEvents()
    install_error_handlers(app)
    app.add_middleware(RequestGuard, settings=settings, registry=registry)
    for router in routers():
        app.include_router(router, prefix=API_PREFIX)
    install_docs(app, API_PREFIX)
    install_ui(app)  # the web pages, beside the API (skillbank.ui)
    _document_security(app, settings)
    return app
