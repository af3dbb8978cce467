"""Compositions: queue one (POST), follow it, read its product automaton, download its policy.

``POST /compositions`` only resolves, checks and enqueues (see
:func:`skillbank.api.submit.submit_composition`): ``202`` with the new composition and its
job, or ``200`` with the composition of the same pinned query, method and options computed
(or being computed) before. Refusals: ``422`` for a malformed query (with its column), bad
options, incompatible skills or more than ten distinct skills; ``404`` for an unknown skill or
version (with close matches); ``409`` for an archived version.

A composition's read resolves its references as written again (``stale``, ``moved``);
``POST /compositions/{id}/recompose`` composes them again, only when asked: ``202`` with the
new composition (``recomposed_from`` = id), ``200`` with the existing composition of the
versions they resolve to now, ``409`` when nothing moved (nor for a failed composition:
composing its formula again retries it) or its references were not recorded.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Any, Literal

from fastapi import APIRouter, Body, Header, Path, Query, Request, Response
from fastapi.responses import JSONResponse, PlainTextResponse, StreamingResponse

from skillbank.acceptance import Acceptance
from skillbank.api.conditional import none_match
from skillbank.api.deps import ReadAccess, RegistryDep, WriteAccess, principal
from skillbank.api.errors import error_responses
from skillbank.api.executor import wake_executor
from skillbank.api.schemas import (
    ID_PATTERN,
    CompositionCreate,
    CompositionPage,
    CompositionPlanRead,
    CompositionRead,
    CompositionSubmitted,
    JobRead,
    RecomposeCreate,
    ValidationRead,
)
from skillbank.automata import FSPA, product
from skillbank.compose.query import Query as ParsedQuery
from skillbank.compose.query import parse_query
from skillbank.errors import ConfigError, SpecNotCoveredError
from skillbank.registry import Registry
from skillbank.registry.compositions import CompositionInfo, CompositionStore
from skillbank.registry.validations import ValidationInfo, ValidationStore

if TYPE_CHECKING:
    from skillbank.api.submit import Submission

router = APIRouter(tags=["compositions"])

CompositionPath = Annotated[str, Path(pattern=ID_PATTERN, description="A composition id")]
#: Products larger than this are not drawn (DOT); their JSON is always available.
MAX_DOT_STATES = 2000
_ZIP = {"application/zip": {"schema": {"type": "string", "format": "binary"}}}


def composition_read(
    registry: Registry,
    c: CompositionInfo,
    validations: Sequence[ValidationInfo] | None = None,
) -> CompositionRead:
    """The API view of a composition, with its validations (loaded here unless given)."""
    if validations is None:
        validations = ValidationStore(registry.db).of_composition(c.id)
    return CompositionRead.of_with(c, validations)


@router.post(
    "/compositions",
    status_code=202,
    response_model=CompositionSubmitted | CompositionPlanRead,
    responses={
        200: {
            "model": CompositionSubmitted | CompositionPlanRead,
            "description": "The same composition exists, or the plan of a dry run",
        },
        **error_responses(401, 403, 404, 409, 422),
    },
)
def create_composition(
    body: Annotated[CompositionCreate, Body()],
    request: Request,
    response: Response,
    registry: RegistryDep,
    token: WriteAccess,
) -> CompositionSubmitted | CompositionPlanRead:
    """Queue the composition of stored skills named by ``formula``, or of those found for
    ``spec`` over ``world`` (422 naming each part of the spec no stored skill serves, with the
    closest stored specs; with ``temporal``, composed along the spec's automaton when no
    Boolean combination exists; with ``dry_run``, the plan alone); nothing runs here."""
    # imported on first use: checking options imports torch, which the server starts without
    from skillbank.api.submit import (  # noqa: PLC0415
        submit_composition,
        submit_composition_by_spec,
    )

    validate = {} if body.validate_ is True else body.validate_ or None
    if body.spec is not None and body.world is not None:
        from skillbank.api.submit_training import with_training_requests  # noqa: PLC0415

        try:
            found, plan = submit_composition_by_spec(
                registry,
                body.spec,
                body.world,
                method=body.method,
                extraction=body.extraction,
                options=body.options,
                validate=validate,
                created_by=principal(token),
                temporal=body.temporal,
                dry_run=body.dry_run,
            )
        except SpecNotCoveredError as exc:
            raise with_training_requests(exc, body.world) from None
        if found is None:
            response.status_code = 200
            doc = plan.to_dict()
            return CompositionPlanRead(mode=str(doc.get("mode", "boolean")), plan=doc)
        submission = found
    else:
        submission = submit_composition(
            registry,
            body.formula or "",
            method=body.method,
            extraction=body.extraction,
            options=body.options,
            validate=validate,
            created_by=principal(token),
        )
    return _submitted(registry, request, response, submission, f"{request.url.path}/")


def _submitted(
    registry: Registry, request: Request, response: Response, submission: Submission, base: str
) -> CompositionSubmitted:
    """The answer to a submission: 202 when a job was queued, else 200; ``Location`` is the
    composition's address (``base`` + its id)."""
    if submission.queued or submission.validation is not None:
        wake_executor(request)
    composition = submission.composition
    response.status_code = 202 if submission.queued else 200
    response.headers["Location"] = f"{base}{composition.id}"
    validation = submission.validation
    return CompositionSubmitted(
        queued=submission.queued,
        composition=composition_read(registry, composition),
        job=None if composition.job is None else JobRead.of(composition.job),
        validation=None if validation is None else ValidationRead.of(validation),
    )


@router.post(
    "/compositions/{composition_id}/recompose",
    status_code=202,
    response_model=CompositionSubmitted,
    responses={
        200: {
            "model": CompositionSubmitted,
            "description": "The composition of the versions the references resolve to now "
            "exists already",
        },
        409: error_responses(409)[409]
        | {
            "description": "Nothing moved (every reference resolves to the version it was "
            "composed with), its references were not recorded, or a version they resolve to "
            "now is archived"
        },
        **error_responses(401, 403, 404, 422),
    },
)
def recompose(
    composition_id: CompositionPath,
    request: Request,
    response: Response,
    registry: RegistryDep,
    token: WriteAccess,
    body: Annotated[RecomposeCreate | None, Body()] = None,
) -> CompositionSubmitted:
    """Compose a stale composition's references (as written) again, with its method and
    options: a new composition recording ``recomposed_from``; nothing is ever recomposed
    without this request."""
    from skillbank.api.submit import submit_recomposition  # noqa: PLC0415 (imports torch)

    wanted = None if body is None else body.validate_
    validate = {} if wanted is True else wanted or None
    submission = submit_recomposition(
        registry, composition_id, validate=validate, created_by=principal(token)
    )
    base = request.url.path.removesuffix(f"{composition_id}/recompose")
    return _submitted(registry, request, response, submission, base)


@router.get(
    "/compositions", response_model=CompositionPage, responses=error_responses(401, 403, 422)
)
def list_compositions(
    registry: RegistryDep,
    _token: ReadAccess,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
) -> CompositionPage:
    """Compositions, newest first."""
    items, count = CompositionStore(registry).list(offset=offset, limit=limit)
    validations = ValidationStore(registry.db).of_compositions([c.id for c in items])
    return CompositionPage(
        data=[composition_read(registry, c, validations[c.id]) for c in items], count=count
    )


@router.get(
    "/compositions/{composition_id}",
    response_model=CompositionRead,
    responses=error_responses(401, 403, 404, 422),
)
def get_composition(
    composition_id: CompositionPath, registry: RegistryDep, _token: ReadAccess
) -> CompositionRead:
    """Status (with progress while running, the reason once failed), operands and results."""
    return composition_read(registry, CompositionStore(registry).get(composition_id))


def _product_documents(
    registry: Registry, c: CompositionInfo, query: ParsedQuery
) -> dict[str, Any]:
    components = [
        {
            "skill": op.skill,
            "version": op.version,
            "fspa": dict(registry.get_version(op.skill, op.version).fspa),
        }
        for op in c.operands
    ]
    return {
        "formula": c.formula,
        "acceptance": str(query.acceptance()),
        "components": components,
        "summary": None if c.product is None else dict(c.product),
    }


def _product_dot(documents: dict[str, Any], acceptance: Acceptance) -> str:
    fspas = [FSPA.from_json(c["fspa"]) for c in documents["components"]]
    bound = math.prod(f.n_states for f in fspas)
    if bound > MAX_DOT_STATES:
        raise ConfigError(
            f"the product may have {bound} states; only products of at most "
            f"{MAX_DOT_STATES} are drawn (its JSON is served without format=dot)"
        )
    return product(fspas, acceptance).to_dot()


@router.get(
    "/compositions/{composition_id}/fspa",
    response_model=None,
    responses={
        200: {
            "description": "The product automaton: its components' FSPA documents and its "
            "acceptance (JSON), or Graphviz DOT with `format=dot`",
            "content": {
                "application/json": {"schema": {"type": "object"}},
                "text/vnd.graphviz": {"schema": {"type": "string"}},
            },
        },
        **error_responses(401, 403, 404, 422),
    },
)
def get_product_fspa(
    composition_id: CompositionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    format: Annotated[Literal["json", "dot"], Query()] = "json",
) -> Response:
    """The composition's product FSPA (components and acceptance; DOT for small products)."""
    c = CompositionStore(registry).get(composition_id)
    query = parse_query(c.formula)
    documents = _product_documents(registry, c, query)
    if format == "json":
        return JSONResponse(documents)
    dot = _product_dot(documents, query.acceptance())
    return PlainTextResponse(dot, media_type="text/vnd.graphviz")


_POLICY = "/compositions/{composition_id}/policy"


@router.get(
    _POLICY,
    response_class=Response,
    responses={
        200: {"description": "The composed-policy zip (ETag = its sha256)", "content": _ZIP},
        304: {"description": "Not modified (If-None-Match matched the ETag)"},
        409: error_responses(409)[409] | {"description": "The policy is not ready (yet)"},
        **error_responses(401, 403, 404, 422),
    },
)
def download_policy(
    composition_id: CompositionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """Stream the composed-policy bundle (``skillbank.runtime.load_policy`` runs it)."""
    return _policy(registry, composition_id, if_none_match, with_body=True)


@router.head(
    _POLICY,
    response_class=Response,
    responses={
        200: {"description": "The headers of the policy's GET (ETag = its sha256), no body"},
        304: {"description": "Not modified (If-None-Match matched the ETag)"},
        409: error_responses(409)[409] | {"description": "The policy is not ready (yet)"},
        **error_responses(401, 403, 404, 422),
    },
)
def policy_headers(
    composition_id: CompositionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """What a GET of the policy answers, without the body."""
    return _policy(registry, composition_id, if_none_match, with_body=False)


def _policy(
    registry: Registry, composition_id: str, if_none_match: str | None, with_body: bool
) -> Response:
    policy = CompositionStore(registry).policy(composition_id)
    etag = f'"{policy.sha256}"'
    if none_match(if_none_match, etag):
        return Response(status_code=304, headers={"ETag": etag})
    headers = {
        "ETag": etag,
        "Content-Length": str(policy.size),
        "Content-Disposition": f'attachment; filename="composition-{composition_id}.zip"',
    }
    if not with_body:
        return Response(status_code=200, headers=headers, media_type="application/zip")
    return StreamingResponse(
        registry.blobs.iter_bytes(policy.sha256), media_type="application/zip", headers=headers
    )
