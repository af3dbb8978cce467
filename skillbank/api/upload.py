"""Streaming multipart upload of a bundle to a temporary file, within the size limit.

The body is parsed as it arrives (python-multipart's push parser) so that a large bundle
never sits in memory and an oversized one is refused as soon as it crosses the limit. The
temporary file is one of the registry's (:class:`skillbank.registry.scratch.ScratchDir`), so
that one left by a killed server is removed at the next start or by ``skillbank db gc``.

Besides the ``bundle`` file, the form may hold the small fields of :data:`FORM_FIELDS`
(``accept_world_mismatch``: ``true`` registers a bundle whose world fingerprint is not the
server's, with a warning; ``training_supplement``: a JSON object adding to the stored training
record what the bundle's lacks, :func:`skillbank.skills.record.check_supplement`); other
fields are ignored.

Routes that stream an upload are marked with :func:`streams_upload`: the request guard
(:mod:`skillbank.api.guard`) gives their body the upload limit instead of the JSON one.
"""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, TypeVar

from fastapi import Request
from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import MultipartParser, parse_options_header

from skillbank.config import Settings
from skillbank.errors import ArtifactError, InvalidRequestError, LimitExceededError
from skillbank.registry.scratch import ScratchDir
from skillbank.skills.bundle.manifest import parse_json_object

FIELD = "bundle"
ACCEPT_WORLD_MISMATCH = "accept_world_mismatch"
TRAINING_SUPPLEMENT = "training_supplement"
#: The form's small fields besides the bundle.
FORM_FIELDS = (ACCEPT_WORLD_MISMATCH, TRAINING_SUPPLEMENT)
MAX_FIELD_BYTES = 16
#: A training supplement's JSON, at most (a zoo skill's history is a few kilobytes).
MAX_SUPPLEMENT_BYTES = 64 * 1024
_FIELD_LIMITS = {TRAINING_SUPPLEMENT: MAX_SUPPLEMENT_BYTES}
FORM_OVERHEAD = 128 * 1024  # boundaries, part headers and small fields around the file
_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off", ""}

Endpoint = TypeVar("Endpoint", bound=Callable[..., object])
_STREAMING: set[Callable[..., object]] = set()


def streams_upload(endpoint: Endpoint) -> Endpoint:
    """Mark a route's endpoint as one that streams a bundle upload (see :func:`body_limit`)."""
    _STREAMING.add(endpoint)
    return endpoint


def body_limit(endpoint: object, settings: Settings) -> int:
    """The largest request body the route of ``endpoint`` accepts, in bytes."""
    if endpoint in _STREAMING:
        return settings.max_upload_bytes + FORM_OVERHEAD
    return settings.max_body_bytes


@dataclass(frozen=True)
class Upload:
    """A received upload: the bundle's temporary file and the form's flags."""

    path: Path
    accept_world_mismatch: bool = False
    training_supplement: dict[str, Any] | None = None


def _flag(name: str, value: bytes | None) -> bool:
    if value is None:
        return False
    text = value.decode("ascii", "replace").strip().lower()
    if text in _TRUE or text in _FALSE:
        return text in _TRUE
    raise InvalidRequestError(
        f"form field {name!r} must be true or false, got {text[:MAX_FIELD_BYTES]!r}",
        field=name,
    )


def _json_field(name: str, value: bytes | None) -> dict[str, Any] | None:
    """A form field holding a JSON object (None when absent)."""
    if value is None:
        return None
    try:
        return parse_json_object(value, f"form field {name!r}")
    except ArtifactError as exc:
        raise InvalidRequestError(exc.message, field=name) from None


@dataclass
class _Collector:
    """Callbacks of the multipart parser: the ``bundle`` part goes to ``dest``, the fields of
    :data:`FORM_FIELDS` to ``fields``."""

    dest: BinaryIO
    limit: int
    size: int = 0
    found: bool = False
    fields: dict[str, bytes] = field(default_factory=dict)
    _in_bundle: bool = False
    _in_field: str = ""
    _headers: dict[bytes, bytes] = field(default_factory=dict)
    _field: bytearray = field(default_factory=bytearray)
    _value: bytearray = field(default_factory=bytearray)

    def on_part_begin(self) -> None:
        self._headers, self._in_bundle, self._in_field = {}, False, ""

    def on_header_field(self, data: bytes, start: int, end: int) -> None:
        self._field += data[start:end]

    def on_header_value(self, data: bytes, start: int, end: int) -> None:
        self._value += data[start:end]

    def on_header_end(self) -> None:
        self._headers[bytes(self._field).lower()] = bytes(self._value)
        self._field, self._value = bytearray(), bytearray()

    def on_headers_finished(self) -> None:
        _, params = parse_options_header(self._headers.get(b"content-disposition", b""))
        name = params.get(b"name")
        if name == FIELD.encode():
            if self.found:
                raise InvalidRequestError(f"the upload has more than one {FIELD!r} field")
            self.found = self._in_bundle = True
        elif name is not None and name.decode("latin-1") in FORM_FIELDS:
            self._in_field = name.decode("latin-1")
            if self._in_field in self.fields:
                raise InvalidRequestError(f"the upload has more than one {self._in_field!r} field")
            self.fields[self._in_field] = b""

    def on_part_data(self, data: bytes, start: int, end: int) -> None:
        if self._in_field:
            value = self.fields[self._in_field] + data[start:end]
            if len(value) > _FIELD_LIMITS.get(self._in_field, MAX_FIELD_BYTES):
                raise InvalidRequestError(f"form field {self._in_field!r} is too long")
            self.fields[self._in_field] = value
            return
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


@contextlib.asynccontextmanager
async def receive_bundle(
    request: Request, limit: int, scratch: ScratchDir
) -> AsyncIterator[Upload]:
    """Stream the ``bundle`` field of a multipart request to a temporary file of ``scratch``;
    the upload with the form's flags (:data:`FORM_FIELDS`).

    The file exists while the block runs. Raises :class:`LimitExceededError` (413) beyond
    ``limit`` bytes and :class:`InvalidRequestError` (422) for anything but one ``bundle``
    field, or a flag that is neither true nor false. The body as a whole is bounded by the
    request guard.
    """
    boundary = _boundary(request)
    with scratch.file(suffix=".zip") as (path, dest):
        collector = _Collector(dest, limit)
        parser = MultipartParser(boundary, _callbacks(collector))  # type: ignore[arg-type]
        async for chunk in request.stream():
            _feed(parser, chunk)
        _feed(parser, None)
        if not collector.found:
            raise InvalidRequestError(f"the upload has no {FIELD!r} file field")
        accept = _flag(ACCEPT_WORLD_MISMATCH, collector.fields.get(ACCEPT_WORLD_MISMATCH))
        supplement = _json_field(TRAINING_SUPPLEMENT, collector.fields.get(TRAINING_SUPPLEMENT))
        dest.flush()
        yield Upload(path, accept_world_mismatch=accept, training_supplement=supplement)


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
