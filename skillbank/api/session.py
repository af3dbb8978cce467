"""The browser's session: an API token in an HttpOnly cookie, and the CSRF token that goes with it.

A browser sends no ``Authorization`` header, so signing in (``POST /sign-in``, the pages'
:mod:`skillbank.ui.session`) puts the token itself in the cookie :data:`SESSION_COOKIE`:
``HttpOnly`` (no script of a page, injected or not, can read it), ``SameSite=Strict`` (no
other site's page makes the browser send it), ``Path=/``, ``Secure`` over HTTPS, and no
expiry (it ends with the browser). Keeping the token rather than a server-side session id
needs no table: the database still holds only the token's sha256, and revoking the token ends
every session signed in with it at once.

Every request that the cookie authenticates with a method that can write (anything but
``GET``, ``HEAD``, ``OPTIONS``) must carry the session's CSRF token in the header
:data:`CSRF_HEADER` (the pages' script sends it; the sign-out form, a plain form, sends it as
the field :data:`CSRF_FIELD`). The CSRF token is an HMAC of a fixed label under the token's
secret: bound to the session, unforgeable without the secret, and kept nowhere. The pages
carry it in a ``<meta>`` tag, which only a page of this server's origin can read. A request
with a bearer header needs none: no other site can make a browser send that header.
"""

from __future__ import annotations

import hashlib
import hmac

from starlette.requests import HTTPConnection
from starlette.responses import Response

from skillbank.errors import CSRFError

#: The cookie holding a signed-in browser's token.
SESSION_COOKIE = "skillbank_session"
#: The header carrying the session's CSRF token on a write the cookie authenticates.
CSRF_HEADER = "X-CSRF-Token"
#: The form field carrying it where a plain form posts (sign-out).
CSRF_FIELD = "csrf_token"
#: The request scope's key of the session's CSRF token, once the cookie authenticated it.
CSRF_KEY = "skillbank.csrf"
#: Methods that never write: a cookie authenticates them without a CSRF token.
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_LABEL = b"skillbank csrf v1"


def session_secret(request: HTTPConnection) -> str | None:
    """The token the session cookie holds, if the request has one."""
    return request.cookies.get(SESSION_COOKIE) or None


def csrf_token(secret: str) -> str:
    """The CSRF token of the session signed in with ``secret``: ``HMAC-SHA256(secret, label)``."""
    return hmac.new(secret.encode("utf-8"), _LABEL, hashlib.sha256).hexdigest()


def check_csrf(secret: str, presented: str | None) -> None:
    """Refuse a write the cookie of ``secret`` authenticates unless ``presented`` is its CSRF
    token (compared in constant time)."""
    if not presented:
        raise CSRFError(
            f"a write authenticated by the session cookie needs the {CSRF_HEADER} header "
            "(the token in the page's csrf-token meta tag); an API client sends "
            "`Authorization: Bearer <token>` instead",
            header=CSRF_HEADER,
        )
    if not hmac.compare_digest(presented.encode("utf-8"), csrf_token(secret).encode("utf-8")):
        raise CSRFError(
            f"the {CSRF_HEADER} header does not match this session (reload the page: "
            "the session may have changed)",
            header=CSRF_HEADER,
        )


def check_same_origin(request: HTTPConnection) -> None:
    """Refuse a sign-in or sign-out posted by another site's page (the browser says whose
    page it was in ``Sec-Fetch-Site`` and ``Origin``): no cookie protects those two yet."""
    site = request.headers.get("sec-fetch-site")
    if site is not None and site not in ("same-origin", "none"):
        raise CSRFError(f"a form of another site ({site}) cannot sign this browser in or out")
    origin = request.headers.get("origin")
    own = f"{request.url.scheme}://{request.url.netloc}"
    if origin is not None and origin != own:
        raise CSRFError(f"a form of {origin} cannot sign this browser in or out of {own}")


def set_session_cookie(response: Response, request: HTTPConnection, secret: str) -> None:
    """Sign the browser in: the token in the session cookie."""
    response.set_cookie(
        SESSION_COOKIE,
        secret,
        path="/",
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )


def clear_session_cookie(response: Response, request: HTTPConnection) -> None:
    """Sign the browser out: the session cookie expired."""
    response.delete_cookie(
        SESSION_COOKIE,
        path="/",
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https",
    )
