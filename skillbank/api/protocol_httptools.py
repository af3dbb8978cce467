"""uvicorn's httptools protocol with the answers of :mod:`skillbank.api.protocol`.

Imported only when ``httptools`` is installed (:func:`skillbank.api.protocol.protocol_options`).
llhttp parses a head of any length, buffering it whole, so the limit is kept here: the bytes
that arrive while a head is incomplete are counted, and once they pass
``h11_max_incomplete_event_size`` (``Settings.max_header_bytes``) the request is answered with
431 in the error shape and the connection closed, as h11 does with the same option. The count
restarts when a head completes; body bytes are not counted.
"""

from __future__ import annotations

from h11._connection import DEFAULT_MAX_INCOMPLETE_EVENT_SIZE
from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol

from skillbank.api.protocol import error_answer, error_headers


class SkillbankHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol: a bounded head, unparsable requests in the error shape."""

    # bytes of the head being received; None while a body is (after its head completed)
    _head_bytes: int | None = 0
    _too_large = False

    @property
    def _limit(self) -> int:
        return self.config.h11_max_incomplete_event_size or DEFAULT_MAX_INCOMPLETE_EVENT_SIZE

    def data_received(self, data: bytes) -> None:
        """Feed ``data`` to the parser; 431 once an incomplete head passes the limit."""
        if self._head_bytes is not None:
            self._head_bytes += len(data)
        super().data_received(data)
        if (
            self._head_bytes is not None
            and self._head_bytes > self._limit
            and not self.transport.is_closing()
        ):
            self._too_large = True
            self.send_400_response("request head too large")

    def on_headers_complete(self) -> None:
        """The head is whole: stop counting until the next request begins."""
        self._head_bytes = None
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        """The request is whole: what arrives next is the next request's head."""
        self._head_bytes = 0
        super().on_message_complete()

    def send_400_response(self, msg: str) -> None:
        """Answer an unparsable request in the error shape (431: head too large) and close."""
        status, body = error_answer(self._too_large, self._limit, msg)
        content = [STATUS_LINE[status]]
        for name, value in [*self.server_state.default_headers, *error_headers(body)]:
            content.extend([name, b": ", value, b"\r\n"])
        content.extend([b"\r\n", body])
        self.transport.write(b"".join(content))
        self.transport.close()
