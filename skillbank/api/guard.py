"""The request guard: every request body bounded, and access decided before it is read.

One pure-ASGI middleware (installed by ``create_app``) stands between the server and the
app's routing. It refuses a request head (request line and headers) longer than
``max_header_bytes`` with 431. (uvicorn parses a head that arrives in one read of the socket
whatever its length and itself refuses only one it has to wait for beyond that length; see
:mod:`skillbank.api.protocol`.) It holds back the body until the app first asks for it; by
then the route is known (``scope["route"]``), and before handing over a single byte the guard

* decides access for the scopes the route demands (:func:`skillbank.api.deps.decide_access`,
  the same check as the route's dependencies, whose token it keeps for them): a request with
  no valid token is refused without its body being read;
* takes the route's limit (:func:`skillbank.api.upload.body_limit`: ``max_upload_bytes`` for a
  route that streams an upload, ``max_body_bytes`` for every other) and refuses a request
  whose ``Content-Length`` exceeds it.

While the body is read it counts the bytes as they arrive, so that a body without a length
(chunked) is refused as soon as it crosses the limit; a JSON body is held back at its end until
its nesting is checked against :data:`skillbank.bounds.MAX_NESTING_DEPTH` (422 beyond), before
the app's parser recurses into it. A refusal is answered by the guard itself
in the error shape (431, 413, 401, 403), whatever the app makes of the exception it sees
meanwhile. Any answer given before the body was read to its end closes the connection, so that
the server does not go on reading what nobody will use.
"""

from __future__ import annotations

from typing import Any

from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from skillbank.api.deps import decide_access, scopes_required
from skillbank.api.errors import error_response
from skillbank.api.upload import body_limit
from skillbank.bounds import check_json_depth
from skillbank.config import Settings
from skillbank.errors import (
    InvalidRequestError,
    LimitExceededError,
    RequestHeadTooLargeError,
    SkillbankError,
)
from skillbank.registry import Registry


class RequestGuard:
    """ASGI middleware bounding request bodies and deciding access before they are read."""

    def __init__(self, app: ASGIApp, *, settings: Settings, registry: Registry) -> None:
        self.app = app
        self.settings = settings
        self.registry = registry

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass non-HTTP scopes through; run each HTTP request through the guard."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        await _Exchange(self, scope, receive, send).run()


def _declared_length(scope: Scope) -> int | None:
    for name, value in scope["headers"]:
        if name == b"content-length":
            text = value.decode("latin-1").strip()
            return int(text) if text.isdigit() else None
    return None


def _head_size(scope: Scope) -> int:
    """Bytes of the request line and headers, as sent (give or take the spaces)."""
    line = len(scope["method"]) + len(scope.get("raw_path") or b"") + len(scope["query_string"])
    return line + sum(len(name) + len(value) + 4 for name, value in scope["headers"])


def _is_json(scope: Scope) -> bool:
    """Whether the body is one the app parses as JSON (FastAPI's rule: ``application/*json``)."""
    for name, value in scope["headers"]:
        if name == b"content-type":
            kind: str = value.decode("latin-1").split(";", 1)[0].strip().lower()
            main, _, sub = kind.partition("/")
            return main == "application" and (sub == "json" or sub.endswith("+json"))
    return False


def _has_body(scope: Scope) -> bool:
    declared = _declared_length(scope)
    if declared is not None:
        return declared > 0
    return any(name == b"transfer-encoding" for name, _ in scope["headers"])


class _Exchange:
    """One request through the guard."""

    def __init__(self, guard: RequestGuard, scope: Scope, receive: Receive, send: Send) -> None:
        self.guard, self.scope = guard, scope
        self._receive, self._send = receive, send
        self.limit: int | None = None  # set when the app first asks for the body
        self.received = 0
        self.body_done = not _has_body(scope)
        self.json: list[bytes] | None = [] if _is_json(scope) else None  # kept to be checked
        self.refusal: SkillbankError | None = None
        self.started = False  # whether an answer has begun (the app's or the guard's)
        self.answered = False  # whether the guard gave it

    async def run(self) -> None:
        limit = self.guard.settings.max_header_bytes
        if _head_size(self.scope) > limit:
            self.refusal = RequestHeadTooLargeError(
                f"the request head exceeds {limit} bytes", limit=limit
            )
            await self._answer(self.refusal)
            return
        try:
            await self.guard.app(self.scope, self.receive, self.send)
        except Exception:
            if self.refusal is None:
                raise
        if self.refusal is not None and not self.started:
            await self._answer(self.refusal)

    def _refuse(self, exc: SkillbankError) -> SkillbankError:
        self.refusal = exc
        return exc

    async def _admit(self) -> None:
        """Limit and access of the route now known, before any byte of the body is read."""
        route: Any = self.scope.get("route")
        self.limit = body_limit(getattr(route, "endpoint", None), self.guard.settings)
        scopes = scopes_required(getattr(route, "dependant", None))
        try:
            await decide_access(
                Request(self.scope), self.guard.registry, self.guard.settings, scopes
            )
        except SkillbankError as exc:
            raise self._refuse(exc) from None
        declared = _declared_length(self.scope)
        if declared is not None and declared > self.limit:
            raise self._too_large(f"a body of {declared} bytes")

    def _too_large(self, what: str) -> SkillbankError:
        return self._refuse(
            LimitExceededError(
                f"{what} exceeds the limit of {self.limit} bytes for this route",
                limit=self.limit,
            )
        )

    async def receive(self) -> Message:
        if self.refusal is not None:
            raise self.refusal
        if self.limit is None:
            await self._admit()
        message = await self._receive()
        if message["type"] == "http.request":
            self.received += len(message.get("body", b""))
            if self.limit is not None and self.received > self.limit:
                raise self._too_large("the body")
            if self.json is not None:
                self.json.append(message.get("body", b""))
            if not message.get("more_body", False):
                self.body_done = True
                self._check_nesting()
        return message

    def _check_nesting(self) -> None:
        """Refuse a JSON body nested beyond the bound before the app's parser recurses into it."""
        if self.json is None:
            return
        text = b"".join(self.json).decode("utf-8", errors="replace")
        self.json = None
        try:
            check_json_depth(text, "the request body", InvalidRequestError)
        except SkillbankError as exc:
            raise self._refuse(exc) from None

    async def send(self, message: Message) -> None:
        if self.refusal is not None and not self.started:
            await self._answer(self.refusal)
        if self.answered:
            return  # the app's own answer to what it saw is replaced by the refusal
        if message["type"] == "http.response.start":
            self.started = True
            if not self.body_done:
                message = {**message, "headers": [*message.get("headers", []), _CLOSE]}
        await self._send(message)

    async def _answer(self, exc: SkillbankError) -> None:
        self.started = self.answered = True
        response = error_response(exc)
        if not self.body_done:
            response.headers["Connection"] = "close"
        await response(self.scope, self._receive, self._send)


_CLOSE = (b"connection", b"close")
