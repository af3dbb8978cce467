"""The pages: server-rendered HTML beside ``/api/v1``, with the same access rule as its reads.

A page needs what a ``GET`` of the API needs (a token with scope ``read`` unless anonymous
reads are allowed, the default; a token presented must be valid). A browser presents its
token through the session cookie it got by signing in (:mod:`skillbank.ui.session`); one
that presents none where a token is needed, or a session whose token was revoked, is sent to
the sign-in form, and back to the page afterwards. Any other error a page meets, the
registry's (unknown skill, composition), access (a bad bearer token, a missing scope) or a
malformed address, is answered by an HTML page with the status and message the API gives
for it (:class:`PageRoute`). Writes are not made by these routes: the compose page's script
calls ``POST /api/v1/compositions`` itself, and a training page's cancel button
``POST /api/v1/trainings/{id}/cancel``, with the session's cookie and CSRF token.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Coroutine
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.routing import APIRoute
from starlette.exceptions import HTTPException as StarletteHTTPException

from skillbank.api.deps import RegistryDep, SettingsDep, authenticate, check_access
from skillbank.api.errors import status_for
from skillbank.api.routes.params import NamePath, VersionPath
from skillbank.api.schemas import ID_PATTERN
from skillbank.api.session import clear_session_cookie, session_secret
from skillbank.errors import AuthError, NotFoundError, SkillbankError
from skillbank.methods import METHODS
from skillbank.registry import Registry, TokenInfo
from skillbank.registry.card import CARD_FIELDS, card_facts, render_card
from skillbank.ui import views, worlds
from skillbank.ui.filters import read_filters
from skillbank.ui.render import render_page
from skillbank.ui.sections import (
    composition_sections,
    seed_curves,
    training_sections,
    version_sections,
)

logger = logging.getLogger(__name__)


class PageRoute(APIRoute):
    """A route whose errors are answered as HTML pages carrying the API's status and message."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        """The route's handler, wrapped so that a domain error becomes an error page."""
        handler = super().get_route_handler()

        async def page(request: Request) -> Response:
            try:
                return await handler(request)
            except SkillbankError as exc:
                if isinstance(exc, AuthError) and "authorization" not in request.headers:
                    # a browser without a valid session: to the sign-in form, and back
                    return sign_in_redirect(request, ended=session_secret(request) is not None)
                headers = {"WWW-Authenticate": "Bearer"} if status_for(exc) == 401 else None
                return error_page(request, status_for(exc), exc.code, exc.message, headers)
            except RequestValidationError as exc:
                first = exc.errors()[0] if exc.errors() else {"loc": (), "msg": "invalid"}
                where = ".".join(str(p) for p in first.get("loc", ()))
                message = f"invalid request: {where}: {first.get('msg', '')}"
                return error_page(request, 422, "validation_error", message)
            except StarletteHTTPException as exc:
                return error_page(request, exc.status_code, "http_error", str(exc.detail))
            except Exception:  # the API's answer to the unexpected, as a page
                logger.exception("unexpected error on %s", request.url.path)
                return error_page(request, 500, "internal_error", "internal server error")

        return page


#: Longest ``next`` kept (a page's path and query).
MAX_NEXT = 2000


def safe_next(target: str | None) -> str:
    """``target`` if it is a path of this server (``/...``, never ``//host`` or ``/\\host``,
    which a browser reads as another site), else ``/``: sign-in redirects nowhere else."""
    if not target or len(target) > MAX_NEXT or not target.startswith("/"):
        return "/"
    if target.startswith(("//", "/\\")) or any(c in target for c in "\r\n\t\\"):
        return "/"
    return target


def sign_in_redirect(request: Request, ended: bool) -> RedirectResponse:
    """To the sign-in page, then back to ``request``'s page; ``ended``: the session's token is
    no longer valid, so its cookie goes too."""
    here = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    query = {"next": safe_next(here)}
    if ended:
        query["ended"] = "1"
    answer = RedirectResponse(f"/sign-in?{urlencode(query)}", status_code=303)
    if ended:
        clear_session_cookie(answer, request)
    return answer


def error_page(
    request: Request, status: int, code: str, message: str, headers: dict[str, str] | None = None
) -> HTMLResponse:
    """The page of an error: its status, code and message as the API words them."""
    return render_page(
        request,
        "error.html",
        status=status,
        headers=headers,
        title=f"{status} {code}",
        status_code=status,
        code=code,
        message=message,
    )


async def page_access(
    request: Request, registry: RegistryDep, settings: SettingsDep
) -> TokenInfo | None:
    """The read access a ``GET`` of the API needs (an invalid token is refused)."""
    token = await authenticate(request, registry)
    check_access(settings, token, "read")
    return token


PageAccess = Annotated[TokenInfo | None, Depends(page_access)]
Offset = Annotated[int, Query(ge=0, le=1_000_000)]
Limit = Annotated[int, Query(ge=1, le=views.MAX_LIMIT)]

router = APIRouter(route_class=PageRoute, include_in_schema=False)


@router.get("/", response_class=HTMLResponse)
def skills_page(
    request: Request,
    registry: RegistryDep,
    _token: PageAccess,
    offset: Offset = 0,
    limit: Limit = views.DEFAULT_LIMIT,
) -> HTMLResponse:
    """The skills, filtered (:mod:`skillbank.ui.filters`) and paged as ``GET /api/v1/skills``."""
    query = request.query_params
    filters = read_filters(query, query.getlist("tag"))
    listing = views.list_skills(registry, filters.where, offset=offset, limit=limit)
    return render_page(
        request,
        "skills.html",
        title="Skills",
        listing=listing,
        filters=filters.values,
        tags=filters.tags,
        filtered=filters.any,
        worlds=[w.id for w in registry.list_worlds()],
        pages=views.page_links(listing.count, offset, limit),
        page_base=filters.page_base(),
    )


@router.get("/skills/{name}", response_class=HTMLResponse)
def skill_page(
    request: Request, name: NamePath, registry: RegistryDep, _token: PageAccess
) -> HTMLResponse:
    """A skill, showing its latest version."""
    return _version_page(request, registry, name, "latest")


@router.get("/skills/{name}/versions/{version}", response_class=HTMLResponse)
def version_page(
    request: Request,
    name: NamePath,
    version: VersionPath,
    registry: RegistryDep,
    _token: PageAccess,
) -> HTMLResponse:
    """A version by number, ``latest`` or alias."""
    return _version_page(request, registry, name, version)


@router.get("/skills/{name}/versions/{version}/card", response_class=HTMLResponse)
def card_page(
    request: Request,
    name: NamePath,
    version: VersionPath,
    registry: RegistryDep,
    _token: PageAccess,
) -> HTMLResponse:
    """A version's model card: its manifest's description, licence and citation, its
    automaton and curve drawn, and the Markdown ``GET .../card`` serves."""
    view = views.version_view(registry, name, version)
    facts = card_facts(registry, name, str(view.version.version))
    return render_page(
        request,
        "card.html",
        title=f"{view.version.name} v{view.version.version} model card",
        view=view,
        card={k: facts.card.get(k, "") for k in CARD_FIELDS},
        markdown=render_card(facts),
        **version_sections(view),
    )


def _version_page(request: Request, registry: Registry, name: str, ref: str) -> HTMLResponse:
    view = views.version_view(registry, name, ref)
    return render_page(
        request,
        "skill.html",
        title=f"{view.version.name} v{view.version.version}",
        view=view,
        **version_sections(view),
    )


@router.get("/worlds", response_class=HTMLResponse)
def worlds_page(request: Request, registry: RegistryDep, _token: PageAccess) -> HTMLResponse:
    """The worlds, as ``GET /api/v1/worlds`` lists them."""
    return render_page(request, "worlds.html", title="Worlds", worlds=worlds.list_worlds(registry))


@router.get("/worlds/{world_id:path}", response_class=HTMLResponse)
def world_page(
    request: Request, world_id: str, registry: RegistryDep, _token: PageAccess
) -> HTMLResponse:
    """One world (an id, which holds a ``/``, or an alias), as ``GET /api/v1/worlds/{id}``."""
    view = worlds.find_world(registry, world_id[:256])
    return render_page(request, "world.html", title=f"World {view.id}", w=view)


@router.get("/compose", response_class=HTMLResponse)
def compose_page(
    request: Request, registry: RegistryDep, _token: PageAccess, formula: str = ""
) -> HTMLResponse:
    """The composition form (its script checks the formula and submits it to the API)."""
    names = [s.name for s in registry.list_skills(offset=0, limit=views.MAX_LIMIT).data]
    return render_page(
        request,
        "compose.html",
        title="Compose",
        formula=formula[:4000],
        methods=METHODS,
        skill_names=names,
    )


def _list_page(
    request: Request, kind: str, items: Any, count: int, offset: int, limit: int, **extra: Any
) -> HTMLResponse:
    """A paged list page (``compositions``, ``trainings``): its template and its page links."""
    return render_page(
        request,
        f"{kind}.html",
        title=kind.capitalize(),
        items=items,
        count=count,
        offset=offset,
        limit=limit,
        pages=views.page_links(count, offset, limit),
        **extra,
    )


@router.get("/compositions", response_class=HTMLResponse)
def compositions_page(
    request: Request,
    registry: RegistryDep,
    _token: PageAccess,
    offset: Offset = 0,
    limit: Limit = views.DEFAULT_LIMIT,
) -> HTMLResponse:
    """Compositions, newest first, paged as ``GET /api/v1/compositions``."""
    items, count = views.list_compositions(registry, offset, limit)
    return _list_page(request, "compositions", items, count, offset, limit)


@router.get("/compositions/{composition_id}", response_class=HTMLResponse)
def composition_page(
    request: Request,
    composition_id: str,
    registry: RegistryDep,
    _token: PageAccess,
) -> HTMLResponse:
    """A composition: status, operands, product automaton, exact report, validations, policy."""
    c = views.get_composition(registry, _check_id(composition_id))
    return render_page(
        request,
        "composition.html",
        title=f"Composition {c.formula}",
        c=c,
        **composition_sections(registry, c),
    )


def _check_id(ident: str, what: str = "composition") -> str:
    """An id of the API's form; any other names no composition (or training: 404, as the
    store says)."""
    if re.fullmatch(ID_PATTERN.strip("^$"), ident) is None:
        raise NotFoundError(f"no {what} {ident!r}", **{f"{what}_id": ident})
    return ident


@router.get("/trainings", response_class=HTMLResponse)
def trainings_page(
    request: Request,
    registry: RegistryDep,
    _token: PageAccess,
    offset: Offset = 0,
    limit: Limit = views.DEFAULT_LIMIT,
) -> HTMLResponse:
    """Trainings, newest first, paged as ``GET /api/v1/trainings``."""
    items, count = views.list_trainings(registry, offset, limit)
    curves = {t.id: seed_curves(t) for t in items}
    return _list_page(request, "trainings", items, count, offset, limit, curves=curves)


@router.get("/trainings/{training_id}", response_class=HTMLResponse)
def training_page(
    request: Request, training_id: str, registry: RegistryDep, _token: PageAccess
) -> HTMLResponse:
    """A training: status and progress, request and config, its curve, the version it
    registered (and the composition it started from), a cancel button while it runs."""
    t = views.get_training(registry, _check_id(training_id, "training"))
    return render_page(
        request, "training.html", title=f"Training {t.name}", t=t, **training_sections(t)
    )


@router.get("/jobs", response_class=HTMLResponse)
def jobs_page(request: Request, registry: RegistryDep, _token: PageAccess) -> HTMLResponse:
    """Jobs: running (with progress), queued, failed (with the reason), the newest succeeded."""
    return render_page(request, "jobs.html", title="Jobs", jobs=views.jobs_by_status(registry))
