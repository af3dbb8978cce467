"""Streaming multipart upload of a bundle to a temporary file, within the size limit.

The body is parsed as it arrives (python-multipart's push parser) so that a large bundle
never sits in memory and an oversized one is refused as soon as it crosses the limit.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

from fastapi import Request
from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import MultipartParser, parse_options_header

from skillbank.errors import InvalidRequestError, LimitExceededError

FIELD = "bundle"
_FORM_OVERHEAD = 64 * 1024  # boundaries, part headers and small fields around the file


@dataclass
class _Collector:
    """Callbacks of the multipart parser: the ``bundle`` part goes to ``dest``."""

    dest: BinaryIO
    limit: int
    size: int = 0
    found: bool = False
    _in_bundle: bool = False
    _headers: dict[bytes, bytes] = field(default_factory=dict)
    _field: bytearray = field(default_factory=bytearray)
    _value: bytearray = field(default_factory=bytearray)

    def on_part_begin(self) -> None:
        self._headers, self._in_bundle = {}, False

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._field += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._value += data[start:end]

    def on_header_end(self) -> None:
        self._headers[bytes(self._field).lower()] = bytes(self._value)
        self._field, self._value = bytearray(), bytearray()

    def on_headers_finished(self) -> None:
        _, params = parse_options_header(self._headers.get(b"content-disposition", b""))
        if params.get(b"name") == FIELD.encode():
            if self.found:
                raise InvalidRequestError(f"the upload has more than one {FIELD!r} field")
            self.found = self._in_bundle = True

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        if not self._in_bundle:
            return
        self.size += end - start
        if self.size > self.limit:
            raise LimitExceededError(
                f"bundle exceeds the upload limit of {self.limit} bytes", limit=self.limit
            )
        self.dest.write(data[start:end])


def _boundary(request: Request) -> bytes:
    content_type, params = parse_options_header(request.headers.get("content-type", ""))
    if content_type != b"multipart/form-data" or not params.get(b"boundary"):
        raise InvalidRequestError(
            f"expected a multipart/form-data body with a {FIELD!r} file field",
            content_type=request.headers.get("content-type", ""),
        )
    return params[b"boundary"]


async def receive_bundle(request: Request, limit: int, directory: str | None = None) -> Path:
    """Stream the ``bundle`` field of a multipart request to a temporary file; its path.

    The caller deletes the file. Raises :class:`LimitExceededError` (413) beyond ``limit``
    bytes and :class:`InvalidRequestError` (422) for anything but one ``bundle`` field.
    """
    boundary = _boundary(request)
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit + _FORM_OVERHEAD:
        raise LimitExceededError(
            f"upload of {declared} bytes exceeds the limit of {limit} bytes", limit=limit
        )
    fd, name = tempfile.mkstemp(prefix="skillbank-upload-", suffix=".zip", dir=directory)
    path = Path(name)
    try:
        with os.fdopen(fd, "wb") as dest:
            collector = _Collector(dest, limit)
            parser = MultipartParser(boundary, _callbacks(collector))  # type: ignore[arg-type]
            received = 0
            async for chunk in request.stream():
                received += len(chunk)
                if received > limit + _FORM_OVERHEAD:
                    raise LimitExceededError(f"upload exceeds the limit of {limit} bytes")
                _feed(parser, chunk)
            _feed(parser, None)
        if not collector.found:
            raise InvalidRequestError(f"the upload has no {FIELD!r} file field")
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return path


def _feed(parser: MultipartParser, chunk: bytes | None) -> None:
    try:
        if chunk is None:
            parser.finalize()
        else:
            parser.write(chunk)
    except MultipartParseError as exc:
        raise InvalidRequestError(f"malformed multipart body: {exc}") from None


def _callbacks(c: _Collector) -> dict[str, object]:
    return {
        "on_part_begin": c.on_part_begin,
        "on_header_field": c.on_header_field,
        "on_header_value": c.on_header_value,
        "on_header_end": c.on_header_end,
        "on_headers_finished": c.on_headers_finished,
        "on_part_data": c.on_part_data,
    }
