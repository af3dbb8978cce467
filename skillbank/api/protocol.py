"""The HTTP protocol of ``skillbank serve``: uvicorn's, its errors in the error shape.

A request the HTTP parser refuses never reaches the app: uvicorn answers it itself, in plain
text, with 400 for every cause. The commonest cause from a client is a request head longer
than ``Settings.max_header_bytes`` (16 KiB), for which HTTP has 431. The protocols here answer
these with the JSON error shape, and 431 when the head was too large; everything else is
uvicorn's.

Two parsers, one behaviour:

* :class:`~skillbank.api.protocol_httptools.SkillbankHttpToolsProtocol` (``httptools``, C;
  the default when it is installed). llhttp has no limit of its own on a head, so the
  protocol counts the bytes that arrive while a head is incomplete and answers 431 once they
  pass the limit.
* :class:`SkillbankH11Protocol` (``h11``, pure Python; the fallback). It replaces only
  ``send_400_response``; the limit is h11's own.

Both read the limit from uvicorn's ``h11_max_incomplete_event_size`` option, which travels
with uvicorn's config to every worker process.

Either way the limit applies to a head that is still incomplete: one that arrives whole in one
read of the socket (up to 256 KiB) is parsed whatever its length. Those reach the app, where
the request guard (:mod:`skillbank.api.guard`) refuses them with the same 431.
"""

from __future__ import annotations

import importlib.util
import json
from typing import Any

import h11
from h11._connection import DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
from uvicorn.protocols.http.h11_impl import H11Protocol

from skillbank.api.errors import error_body
from skillbank.errors import ConfigError, RequestHeadTooLargeError


def error_answer(too_large: bool, limit: int, msg: str) -> tuple[int, bytes]:
    """Status and error-shape body of a request the parser refused (``too_large``: 431)."""
    if too_large:
        status, code = 431, RequestHeadTooLargeError.code
        message, details = f"the request head exceeds {limit} bytes", {"limit": limit}
    else:
        status, code, message, details = 400, "bad_request", msg, {}
    return status, json.dumps(error_body(code, message, details)).encode()


def error_headers(body: bytes) -> list[tuple[bytes, bytes]]:
    """The headers of :func:`error_answer`'s answer: JSON, and the connection closed."""
    return [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
        (b"connection", b"close"),
    ]


class SkillbankH11Protocol(H11Protocol):
    """uvicorn's h11 protocol, answering unparsable requests with the error shape."""

    def send_400_response(self, msg: str) -> None:
        """Answer an unparsable request in the error shape (431: head too large) and close."""
        limit = self.config.h11_max_incomplete_event_size or DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
        status, body = error_answer(len(self.conn.trailing_data[0]) > limit, limit, msg)
        for event in (
            h11.Response(status_code=status, headers=error_headers(body)),
            h11.Data(data=body),
            h11.EndOfMessage(),
        ):
            self.transport.write(self.conn.send(event) or b"")
        self.transport.close()


def httptools_available() -> bool:
    """Whether the ``httptools`` parser is installed."""
    return importlib.util.find_spec("httptools") is not None


def protocol_options(parser: str, max_header_bytes: int) -> dict[str, Any]:
    """The ``uvicorn.run`` keywords of ``parser`` (``auto``: httptools when installed)."""
    if parser == "auto":
        parser = "httptools" if httptools_available() else "h11"
    protocol: type[Any] = SkillbankH11Protocol
    if parser == "httptools":
        if not httptools_available():
            raise ConfigError("SKILLBANK_HTTP_PARSER is httptools, but httptools is not installed")
        # optional library, and a cycle (that module builds on this one)
        from skillbank.api.protocol_httptools import SkillbankHttpToolsProtocol  # noqa: PLC0415

        protocol = SkillbankHttpToolsProtocol
    # both protocols read the head limit from h11's option (see the module docstring)
    return {"http": protocol, "h11_max_incomplete_event_size": max_header_bytes}


__all__ = [
    "SkillbankH11Protocol",
    "error_answer",
    "error_headers",
    "httptools_available",
    "protocol_options",
]
