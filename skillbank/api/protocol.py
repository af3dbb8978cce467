"""The HTTP protocol of ``skillbank serve``: uvicorn's h11 one, its errors in the error shape.

A request the HTTP parser refuses never reaches the app: uvicorn answers it itself, in plain
text, with 400 for every cause. The commonest cause from a client is a request head that h11
has to wait for beyond ``h11_max_incomplete_event_size`` (``Settings.max_header_bytes``, 16
KiB), for which HTTP has 431. :class:`SkillbankH11Protocol` answers these with the JSON error
shape, and 431 when the head was too large. It replaces only ``send_400_response``, uvicorn's
answer to a request h11 cannot parse; everything else is uvicorn's.

h11 applies its limit only to an incomplete head: one that arrives whole in one read of the
socket (up to 256 KiB) is parsed whatever its length. Those reach the app, where the request
guard (:mod:`skillbank.api.guard`) refuses them with the same 431.
"""

from __future__ import annotations

import json

import h11
from h11._connection import DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
from uvicorn.protocols.http.h11_impl import H11Protocol

from skillbank.api.errors import error_body
from skillbank.errors import RequestHeadTooLargeError


class SkillbankH11Protocol(H11Protocol):
    """uvicorn's h11 protocol, answering unparsable requests with the error shape."""

    def send_400_response(self, msg: str) -> None:
        """Answer an unparsable request in the error shape (431: head too large) and close."""
        limit = self.config.h11_max_incomplete_event_size or DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
        if len(self.conn.trailing_data[0]) > limit:
            status, code = 431, RequestHeadTooLargeError.code
            message = f"the request head exceeds {limit} bytes"
            details = {"limit": limit}
        else:
            status, code, message, details = 400, "bad_request", msg, {}
        body = json.dumps(error_body(code, message, details)).encode()
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ]
        for event in (
            h11.Response(status_code=status, headers=headers),
            h11.Data(data=body),
            h11.EndOfMessage(),
        ):
            self.transport.write(self.conn.send(event) or b"")
        self.transport.close()
