"""Dependencies of the routes: the registry, the settings, and scoped authentication."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from skillbank.config import Settings
from skillbank.errors import AuthError, PermissionDeniedError
from skillbank.registry import Registry, TokenInfo
from skillbank.registry import tokens as token_store

_bearer = HTTPBearer(auto_error=False, description="An API token (`skillbank token create`)")


def get_registry(request: Request) -> Registry:
    """The app's registry (set by ``create_app``)."""
    registry: Registry = request.app.state.registry
    return registry


def get_settings(request: Request) -> Settings:
    """The app's settings (set by ``create_app``)."""
    settings: Settings = request.app.state.settings
    return settings


RegistryDep = Annotated[Registry, Depends(get_registry)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


async def current_token(
    registry: RegistryDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> TokenInfo | None:
    """The token presented, if any; an invalid one is refused even where none is needed."""
    if credentials is None:
        return None
    if credentials.scheme.lower() != "bearer" or not credentials.credentials:
        raise AuthError("expected `Authorization: Bearer <token>`")
    return await run_in_threadpool(token_store.authenticate, registry.db, credentials.credentials)


def require(scope: str) -> Callable[..., object]:
    """A dependency demanding ``scope`` (anonymous reads pass when the settings allow them)."""

    async def dependency(
        settings: SettingsDep,
        token: Annotated[TokenInfo | None, Depends(current_token)],
    ) -> TokenInfo | None:
        if token is None:
            if scope == "read" and settings.allow_anonymous_reads:
                return None
            raise AuthError(f"this request needs a bearer token with scope {scope!r}")
        if not token.allows(scope):
            raise PermissionDeniedError(
                f"token {token.name or token.id!r} lacks scope {scope!r}",
                scopes=sorted(token.scopes),
                needed=scope,
            )
        return token

    return dependency


ReadAccess = Annotated[TokenInfo | None, Depends(require("read"))]
WriteAccess = Annotated[TokenInfo | None, Depends(require("write"))]
AdminAccess = Annotated[TokenInfo | None, Depends(require("admin"))]
