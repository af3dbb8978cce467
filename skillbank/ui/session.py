"""Signing a browser in and out: ``GET``/``POST /sign-in``, ``POST /sign-out``.

The sign-in form takes an API token (``skillbank token create``); a valid one is kept in the
session cookie (:mod:`skillbank.api.session`: HttpOnly, SameSite=Strict) and the browser goes
back to the page it came from (``next``, a path of this server only). A page that needs a
token and finds none (anonymous reads off), or finds a session whose token was revoked, sends
the browser here instead of answering 401 (:func:`sign_in_redirect`). Both forms are refused
when another site's page posts them; signing out also needs the session's CSRF token, so that
no other page can sign a browser out.
"""

from __future__ import annotations

import logging
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from skillbank.api.deps import RegistryDep
from skillbank.api.errors import status_for
from skillbank.api.session import (
    CSRF_FIELD,
    check_csrf,
    check_same_origin,
    clear_session_cookie,
    session_secret,
    set_session_cookie,
)
from skillbank.errors import AuthError, CSRFError
from skillbank.registry import tokens
from skillbank.ui.render import render_page
from skillbank.ui.routes import MAX_NEXT, PageRoute, safe_next

logger = logging.getLogger(__name__)

router = APIRouter(route_class=PageRoute, include_in_schema=False)


def _form(
    request: Request, next_page: str, status: int = 200, error: str = "", ended: bool = False
) -> HTMLResponse:
    return render_page(
        request,
        "sign_in.html",
        status=status,
        title="Sign in",
        next=safe_next(next_page),
        error=error,
        ended=ended,
    )


@router.get("/sign-in", response_class=HTMLResponse)
def sign_in_page(request: Request, next: str = "/", ended: bool = False) -> HTMLResponse:
    """The sign-in form."""
    return _form(request, next, ended=ended)


@router.post("/sign-in", response_class=HTMLResponse)
async def sign_in(
    request: Request,
    registry: RegistryDep,
    token: Annotated[str, Form(max_length=200)] = "",
    next: Annotated[str, Form(max_length=MAX_NEXT)] = "/",
) -> Response:
    """Check the token; valid: keep it in the session cookie and go back to ``next``."""
    try:
        check_same_origin(request)
        if not token.strip():
            raise AuthError("paste an API token (skillbank token create --scope read)")
        info = await run_in_threadpool(tokens.authenticate, registry.db, token.strip())
    except (AuthError, CSRFError) as exc:
        return _form(request, next, status_for(exc), exc.message)
    answer = RedirectResponse(safe_next(next), status_code=303)
    set_session_cookie(answer, request, token.strip())
    logger.info("signed in with token %s", info.name or info.id)
    return answer


@router.post("/sign-out")
async def sign_out(
    request: Request, csrf_token: Annotated[str, Form(alias=CSRF_FIELD, max_length=200)] = ""
) -> Response:
    """Forget the session (its cookie expired) and go to the sign-in page."""
    check_same_origin(request)
    secret = session_secret(request)
    if secret is not None:
        check_csrf(secret, csrf_token)
    answer = RedirectResponse("/sign-in", status_code=303)
    clear_session_cookie(answer, request)
    return answer
