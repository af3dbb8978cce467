"""Dependencies of the routes: the registry, the settings, and scoped authentication.

Access is decided once per request by :func:`decide_access`: by the route's dependencies, or
earlier by the request guard (:mod:`skillbank.api.guard`) when the route reads a body, so that
an unauthenticated client is refused before its body is read. The token found is kept in the
request's scope under :data:`TOKEN_KEY`; the dependencies reuse it instead of asking the
database again. A request without an ``Authorization`` header is authenticated by the
browser's session cookie when it has one, a write only with the session's CSRF token
(:mod:`skillbank.api.session`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Annotated, Any

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from skillbank.api import session
from skillbank.config import Settings
from skillbank.errors import AuthError, PermissionDeniedError
from skillbank.registry import Registry, TokenInfo
from skillbank.registry import tokens as token_store

_bearer = HTTPBearer(auto_error=False, description="An API token (`skillbank token create`)")

#: Key of the request scope holding the token access was decided with (``None``: anonymous).
TOKEN_KEY = "skillbank.token"


class _Unread:
    """The credentials not read yet (``None`` means no ``Authorization`` header)."""


UNREAD = _Unread()


# The two getters are coroutines so that FastAPI calls them in the event loop: a plain
# function dependency would cost a hop to the thread pool on every request.
async def get_registry(request: Request) -> Registry:
    """The app's registry (set by ``create_app``)."""
    registry: Registry = request.app.state.registry
    return registry


async def get_settings(request: Request) -> Settings:
    """The app's settings (set by ``create_app``)."""
    settings: Settings = request.app.state.settings
    return settings


RegistryDep = Annotated[Registry, Depends(get_registry)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


async def authenticate(
    request: Request,
    registry: Registry,
    credentials: HTTPAuthorizationCredentials | _Unread | None = UNREAD,
) -> TokenInfo | None:
    """The token the request presents, if any (kept in its scope); an invalid one is refused.

    ``credentials`` are the ``Authorization`` header as the bearer scheme read it, when the
    caller has them already.
    """
    if TOKEN_KEY in request.scope:
        token: TokenInfo | None = request.scope[TOKEN_KEY]
        return token
    if isinstance(credentials, _Unread):
        credentials = await _bearer(request)
    if credentials is None:
        token = _from_session(request, registry)
    elif credentials.scheme.lower() != "bearer" or not credentials.credentials:
        raise AuthError("expected `Authorization: Bearer <token>`")
    else:
        # in the event loop, as the skill read is: one indexed statement costs less than the
        # hop to the thread pool (``tokens.authenticate``)
        token = token_store.authenticate(registry.db, credentials.credentials)
    request.scope[TOKEN_KEY] = token
    return token


def _from_session(request: Request, registry: Registry) -> TokenInfo | None:
    """The token of the browser's session cookie, if any (:mod:`skillbank.api.session`); a
    write it authenticates must carry the session's CSRF token, checked before the token."""
    secret = session.session_secret(request)
    if secret is None:
        return None
    if request.method not in session.SAFE_METHODS:
        session.check_csrf(secret, request.headers.get(session.CSRF_HEADER))
    token = token_store.authenticate(registry.db, secret)
    request.scope[session.CSRF_KEY] = session.csrf_token(secret)
    return token


def principal(token: TokenInfo | None) -> str | None:
    """Who a request acts as, recorded as ``created_by``: the token's name, or its id."""
    return None if token is None else token.name or f"token:{token.id}"


def check_access(settings: Settings, token: TokenInfo | None, scope: str) -> None:
    """Refuse ``token`` (``None``: anonymous) for a request needing ``scope``."""
    if token is None:
        if scope == "read" and settings.allow_anonymous_reads:
            return
        raise AuthError(
            f"this request needs a bearer token (or a signed-in session) with scope {scope!r}"
        )
    if not token.allows(scope):
        raise PermissionDeniedError(
            f"token {token.name or token.id!r} lacks scope {scope!r}",
            scopes=sorted(token.scopes),
            needed=scope,
        )


async def decide_access(
    request: Request, registry: Registry, settings: Settings, scopes: Iterator[str]
) -> TokenInfo | None:
    """The request's token, after checking it grants every scope of ``scopes``.

    A write that demands no scope is left to its route (signing in or out reads the session
    cookie itself, and must not be refused for the CSRF token it has no page to take from).
    """
    needed = list(scopes)
    if not needed and request.method not in session.SAFE_METHODS:
        return None
    token = await authenticate(request, registry)
    for scope in needed:
        check_access(settings, token, scope)
    return token


#: The access dependencies :func:`require` made, with the scope each demands.
_SCOPE_OF: dict[Callable[..., object], str] = {}


def require(scope: str) -> Callable[..., object]:
    """A dependency demanding ``scope`` (anonymous reads pass when the settings allow them)."""

    # One dependency, the bearer scheme its only sub-dependency (which documents the
    # security requirement): FastAPI's cost grows with each dependency it solves.
    async def dependency(
        request: Request,
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    ) -> TokenInfo | None:
        state = request.app.state
        token = await authenticate(request, state.registry, credentials)
        check_access(state.settings, token, scope)
        return token

    _SCOPE_OF[dependency] = scope
    return dependency


def scopes_required(dependant: Any) -> Iterator[str]:
    """The scopes demanded by the access dependencies of a route's ``dependant`` (FastAPI's)."""
    for sub in getattr(dependant, "dependencies", ()):
        scope = _SCOPE_OF.get(sub.call)
        if scope is not None:
            yield scope
        yield from scopes_required(sub)


ReadAccess = Annotated[TokenInfo | None, Depends(require("read"))]
WriteAccess = Annotated[TokenInfo | None, Depends(require("write"))]
AdminAccess = Annotated[TokenInfo | None, Depends(require("admin"))]
