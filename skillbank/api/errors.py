"""Errors over HTTP: one JSON shape, one table from domain errors to statuses.

Every error answer is ``{"error": {"code": ..., "message": ..., "details": {...}}}``. Nothing
below ``skillbank.api`` knows about HTTP; it raises :class:`SkillbankError` subclasses and
:data:`STATUS_BY_ERROR` decides the status here.
"""

from __future__ import annotations

import logging
import math
from typing import Any, cast

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from skillbank import errors as e
from skillbank.api.schemas import ErrorResponse

logger = logging.getLogger(__name__)

#: The one table: the most specific class listed in an error's MRO gives its status.
STATUS_BY_ERROR: dict[type[e.SkillbankError], int] = {
    e.NotFoundError: 404,
    e.SkillNotFoundError: 404,
    e.SpecError: 422,
    e.SpecSyntaxError: 422,
    e.UnknownPredicateError: 422,
    e.SignatureError: 422,
    e.ShapeError: 422,
    e.AutomatonError: 422,
    e.WorldError: 422,
    e.ConfigError: 422,
    e.ArtifactError: 422,
    e.QuerySyntaxError: 422,
    e.IncompatibleSkillsError: 422,
    e.ConflictError: 409,
    e.JobError: 409,
    e.AuthError: 401,
    e.PermissionDeniedError: 403,
    e.LimitExceededError: 413,
    e.RequestHeadTooLargeError: 431,
    e.WorkLimitError: 422,
    e.InvalidRequestError: 422,
    e.DatabaseError: 503,
    e.SkillbankError: 400,
}

_HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    406: "not_acceptable",
    409: "conflict",
    413: "limit_exceeded",
    415: "unsupported_media_type",
    416: "range_not_satisfiable",
    422: "validation_error",
    431: "request_header_fields_too_large",
}

_DESCRIPTIONS = {
    400: "Bad request",
    401: "Missing or invalid bearer token",
    403: "The token lacks the scope this request needs",
    404: "No such skill, version, alias or resource (with close matches)",
    409: "Conflicts with the registry's state",
    413: "Request body or upload larger than the configured limit",
    416: "Requested range not satisfiable",
    422: "Invalid input (request, bundle, spec or FSPA), with the reason",
    503: "Database unreachable or schema not at head",
}


def status_for(exc: e.SkillbankError) -> int:
    """HTTP status of a domain error, from :data:`STATUS_BY_ERROR`."""
    for cls in type(exc).__mro__:
        if cls in STATUS_BY_ERROR:
            return STATUS_BY_ERROR[cls]
    return 500


def json_safe(value: Any) -> Any:
    """``value`` reduced to plain JSON (containers kept, anything else as text)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, set | frozenset):
        return sorted((json_safe(v) for v in value), key=str)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, str | int | float | bool):
        return value
    return str(value)


def error_body(code: str, message: str, details: Any = None) -> dict[str, Any]:
    """The JSON error shape."""
    return {"error": {"code": code, "message": message, "details": json_safe(details or {})}}


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries for the given error statuses (all the same shape)."""
    return {
        status: {"model": ErrorResponse, "description": _DESCRIPTIONS.get(status, "Error")}
        for status in statuses
    }


def _json(status: int, body: dict[str, Any], headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(status_code=status, content=body, headers=headers)


def error_response(exc: e.SkillbankError) -> JSONResponse:
    """The answer to a domain error: its status from the table, the error shape."""
    status = status_for(exc)
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    if status >= 500:
        logger.error("%s: %s", type(exc).__name__, exc)
    return _json(status, error_body(exc.code, exc.message, exc.details), headers)


async def _domain_error(_request: Request, raised: Exception) -> JSONResponse:
    return error_response(cast(e.SkillbankError, raised))  # registered for this class only


async def _validation_error(_request: Request, raised: Exception) -> JSONResponse:
    exc = cast(RequestValidationError, raised)
    errors = [
        {"loc": [str(p) for p in err.get("loc", ())], "msg": str(err.get("msg", ""))}
        for err in exc.errors()
    ]
    first = errors[0] if errors else {"loc": [], "msg": "invalid request"}
    message = f"invalid request: {'.'.join(first['loc'])}: {first['msg']}"
    return _json(422, error_body("validation_error", message, {"errors": errors}))


async def _http_error(_request: Request, raised: Exception) -> JSONResponse:
    exc = cast(StarletteHTTPException, raised)
    code = _HTTP_CODES.get(exc.status_code, "http_error")
    headers = dict(exc.headers) if exc.headers else None
    return _json(exc.status_code, error_body(code, str(exc.detail)), headers)


async def _unexpected(_request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unexpected error", exc_info=exc)
    return _json(500, error_body("internal_error", "internal server error"))


def install_error_handlers(app: FastAPI) -> None:
    """Route every error raised in a request to the JSON error shape."""
    app.add_exception_handler(e.SkillbankError, _domain_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(Exception, _unexpected)
