"""A version: its record, its FSPA (JSON or DOT), its model card (Markdown) and its bundle
(streamed, with ranges)."""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, Query
from fastapi.responses import JSONResponse, PlainTextResponse, Response, StreamingResponse

from skillbank.api.conditional import none_match
from skillbank.api.deps import ReadAccess, RegistryDep
from skillbank.api.errors import error_body, error_responses
from skillbank.api.routes.params import NamePath, VersionPath
from skillbank.api.schemas import SkillVersionRead
from skillbank.automata import FSPA
from skillbank.registry import Registry
from skillbank.registry.card import version_card
from skillbank.registry.domain import SkillVersion

router = APIRouter(tags=["versions"])

_RANGE = re.compile(r"^bytes=(\d*)-(\d*)$")
_ZIP_CONTENT = {"application/zip": {"schema": {"type": "string", "format": "binary"}}}


@router.get(
    "/skills/{name}/versions/{version}",
    response_model=SkillVersionRead,
    responses=error_responses(401, 403, 404, 422),
)
def get_version(
    name: NamePath, version: VersionPath, registry: RegistryDep, _token: ReadAccess
) -> SkillVersionRead:
    """A version by number, ``latest`` or alias."""
    return SkillVersionRead.of(registry.get_version(name, version))


@router.get(
    "/skills/{name}/versions/{version}/fspa",
    response_model=None,
    responses={
        200: {
            "description": "The FSPA as canonical JSON, or Graphviz DOT with `format=dot`",
            "content": {
                "application/json": {"schema": {"type": "object"}},
                "text/vnd.graphviz": {"schema": {"type": "string"}},
            },
        },
        **error_responses(401, 403, 404, 422),
    },
)
def get_fspa(
    name: NamePath,
    version: VersionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    format: Annotated[Literal["json", "dot"], Query()] = "json",
) -> Response:
    """The version's FSPA (its canonical JSON document, or DOT for rendering)."""
    fspa = registry.get_version(name, version).fspa
    if format == "json":
        return JSONResponse(dict(fspa))
    return PlainTextResponse(FSPA.from_json(dict(fspa)).to_dot(), media_type="text/vnd.graphviz")


@router.get(
    "/skills/{name}/versions/{version}/card",
    response_model=None,
    responses={
        200: {
            "description": "The version's model card (Markdown)",
            "content": {"text/markdown": {"schema": {"type": "string"}}},
        },
        **error_responses(401, 403, 404, 422),
    },
)
def get_card(
    name: NamePath, version: VersionPath, registry: RegistryDep, _token: ReadAccess
) -> Response:
    """The version's model card: its bundle's description, licence and citation, spec and
    FSPA, world, training (command, config, curve), validations and lineage, every figure as
    the registry stored it (what ``skillbank skill card NAME@V -o README.md`` writes)."""
    card = version_card(registry, name, version)
    return PlainTextResponse(card, media_type="text/markdown; charset=utf-8")


def parse_range(header: str | None, size: int) -> tuple[int, int] | Literal["invalid"] | None:
    """``[start, stop)`` of a single ``bytes=`` range; None to serve everything.

    Malformed or multi-range headers are ignored (RFC 9110 allows serving the whole
    representation); a syntactically valid range outside the content is ``"invalid"`` (416).
    """
    if header is None:
        return None
    match = _RANGE.match(header.strip())
    if match is None or match.group(1) == match.group(2) == "":
        return None
    first, last = match.group(1), match.group(2)
    if first == "":
        start, stop = max(size - int(last), 0), size
        return (start, stop) if int(last) > 0 and size > 0 else "invalid"
    start = int(first)
    stop = size if last == "" else min(int(last) + 1, size)
    if start >= size or (last != "" and int(last) < start):
        return "invalid"
    return start, stop


_BUNDLE = "/skills/{name}/versions/{version}/bundle"


@router.get(
    _BUNDLE,
    response_class=Response,
    responses={
        200: {"description": "The bundle zip (ETag = its sha256)", "content": _ZIP_CONTENT},
        206: {"description": "The requested byte range of the zip", "content": _ZIP_CONTENT},
        304: {"description": "Not modified (If-None-Match matched the ETag)"},
        **error_responses(401, 403, 404, 416, 422),
    },
)
def download_bundle(
    name: NamePath,
    version: VersionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    range: Annotated[str | None, Header(description="`bytes=start-end`")] = None,
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """Stream the version's canonical bundle zip, read from the chunk store and verified."""
    return _bundle(registry, registry.get_version(name, version), range, if_none_match)


@router.head(
    _BUNDLE,
    response_class=Response,
    responses={
        200: {"description": "The headers of the bundle's GET (ETag = its sha256), no body"},
        304: {"description": "Not modified (If-None-Match matched the ETag)"},
        **error_responses(401, 403, 404, 422),
    },
)
def bundle_headers(
    name: NamePath,
    version: VersionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """What a GET of the bundle answers, without the body (a Range header does not apply)."""
    v = registry.get_version(name, version)
    return _bundle(registry, v, None, if_none_match, with_body=False)


def _bundle(
    registry: Registry,
    v: SkillVersion,
    range: str | None,
    if_none_match: str | None,
    *,
    with_body: bool = True,
) -> Response:
    """The bundle's answer: 304 when If-None-Match matches, 416, 206 for a range, or 200."""
    etag = f'"{v.bundle_sha256}"'
    headers: dict[str, Any] = {
        "ETag": etag,
        "Accept-Ranges": "bytes",
        "Content-Disposition": f'attachment; filename="{v.name}-v{v.version}.zip"',
    }
    if none_match(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag})
    wanted = parse_range(range, v.bundle_size)
    if wanted == "invalid":
        body = error_body("range_not_satisfiable", f"range {range!r} outside {v.bundle_size} bytes")
        return JSONResponse(
            body, status_code=416, headers={"Content-Range": f"bytes */{v.bundle_size}"}
        )
    start, stop = wanted if wanted is not None else (0, v.bundle_size)
    headers["Content-Length"] = str(stop - start)
    status = 200
    if wanted is not None:
        status = 206
        headers["Content-Range"] = f"bytes {start}-{stop - 1}/{v.bundle_size}"
    if not with_body:
        return Response(status_code=status, media_type="application/zip", headers=headers)
    return StreamingResponse(
        registry.iter_bundle(v, start, stop),
        status_code=status,
        media_type="application/zip",
        headers=headers,
    )
