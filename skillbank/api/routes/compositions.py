"""Compositions: queue one (POST), follow it, read its product automaton, download its policy.

``POST /compositions`` only resolves, checks and enqueues (see
:func:`skillbank.workers.submit.submit_composition`): ``202`` with the new composition and its
job, or ``200`` with the composition of the same pinned query, method and options computed
(or being computed) before. Refusals: ``422`` for a malformed query (with its column), bad
options, incompatible skills or more than ten distinct skills; ``404`` for an unknown skill or
version (with close matches); ``409`` for an archived version.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Header, Path, Query, Request, Response
from fastapi.responses import JSONResponse, PlainTextResponse, StreamingResponse
from pydantic import BaseModel, ConfigDict, Field, model_validator

from skillbank.api.conditional import none_match
from skillbank.api.deps import ReadAccess, RegistryDep, WriteAccess
from skillbank.api.errors import error_responses
from skillbank.api.routes.jobs import ID_PATTERN, JobRead, wake_executor
from skillbank.api.routes.validations import ValidationRead
from skillbank.api.schemas import WORLD_ID_PATTERN
from skillbank.errors import ConfigError
from skillbank.methods import Method
from skillbank.registry import Registry, TokenInfo
from skillbank.registry.compositions import CompositionInfo, CompositionStore
from skillbank.registry.meaning import MAX_SPEC_CHARS
from skillbank.registry.validations import ValidationInfo, ValidationStore

router = APIRouter(tags=["compositions"])

CompositionPath = Annotated[str, Path(pattern=ID_PATTERN, description="A composition id")]
#: Products larger than this are not drawn (DOT); their JSON is always available.
MAX_DOT_STATES = 2000
_ZIP = {"application/zip": {"schema": {"type": "string", "format": "binary"}}}


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True)


class CompositionCreate(_Model):
    """Body of ``POST /compositions``."""

    formula: str | None = Field(
        default=None,
        min_length=1,
        max_length=4000,
        description="Skills combined with `&`, `|` and parentheses; `name@3` or `name@alias` "
        "pins (or give `spec` and `world` instead)",
        examples=["traverse & interrupt", "(phi1 | phi2@3) & avoid@production"],
    )
    spec: str | None = Field(
        default=None,
        min_length=1,
        max_length=MAX_SPEC_CHARS,
        description="A TLTL task in place of `formula`: the stored skills of `world` whose "
        "product has exactly its language are found and composed",
        examples=["F r & F g & F b"],
    )
    world: str | None = Field(
        default=None,
        pattern=WORLD_ID_PATTERN,
        description="The world `spec` is over (an id or a short name such as `grid`)",
        examples=["grid"],
    )
    method: Method | None = Field(
        default=None, description="How the critics are combined (default `max`)"
    )
    extraction: str | None = Field(
        default=None,
        max_length=32,
        description="Continuous worlds: `gpi` (zero-shot search over the skills' actors, the "
        "default) or `actor` (an actor trained against the composed critic)",
        examples=["gpi"],
    )
    options: dict[str, Any] | None = Field(
        default=None,
        description="Composition options: alpha, extraction, gpi_samples, gpi_iterations, "
        "gpi_elite, gpi_noise, extraction_updates, distill_updates, objective, seed, exact, "
        "accept_mismatched_rewards",
        examples=[{"alpha": 0.5, "gpi_samples": 16}],
    )
    validate_: bool | dict[str, Any] | None = Field(
        default=None,
        alias="validate",
        description="Validate the policy once composed: `true`, or validation options "
        "(episodes, seed, threshold, sprt, ...)",
    )

    @model_validator(mode="after")
    def _formula_or_spec(self) -> CompositionCreate:
        if (self.formula is None) == (self.spec is None):
            raise ValueError("give exactly one of formula and spec")
        if (self.spec is None) != (self.world is None):
            raise ValueError("spec and world go together")
        return self


class OperandRead(_Model):
    """Component ``position`` of the product: a pinned skill version."""

    position: int
    skill: str
    version: int


class PolicyRead(_Model):
    """The stored composed-policy zip (download it from ``.../policy``)."""

    sha256: str
    size: int
    filename: str


class CompositionRead(_Model):
    """A composition: status, pinned operands, product size, extraction record, validations."""

    id: str
    formula: str = Field(description="The query over pinned versions, as composed")
    method: str
    options: dict[str, Any]
    status: Literal["queued", "running", "succeeded", "failed"]
    progress: float = Field(ge=0.0, le=1.0)
    message: str
    error: str | None = Field(description="Why the composition failed")
    operands: list[OperandRead]
    product: dict[str, Any] | None = Field(description="Product FSPA summary (n_states, ...)")
    record: dict[str, Any] | None = Field(description="Extraction record, exact report (grid)")
    policy: PolicyRead | None
    job: JobRead | None
    validations: list[ValidationRead]
    created_by: str | None
    created_at: datetime
    updated_at: datetime
    by_spec: dict[str, Any] | None = Field(
        default=None,
        description="Asked for by specification: the spec, world, chosen query and skills, "
        "and the proof that the product has the spec's language (states searched)",
    )


class CompositionSubmitted(_Model):
    """The answer to ``POST /compositions``: ``queued`` says whether a job was queued."""

    queued: bool
    composition: CompositionRead
    job: JobRead | None
    validation: ValidationRead | None = None


class CompositionPage(_Model):
    """Compositions, newest first, and their total count."""

    data: list[CompositionRead]
    count: int


def _who(token: TokenInfo | None) -> str | None:
    return None if token is None else token.name or f"token:{token.id}"


def composition_read(
    registry: Registry,
    c: CompositionInfo,
    validations: Sequence[ValidationInfo] | None = None,
) -> CompositionRead:
    """The API view of a composition, with its validations (loaded here unless given)."""
    if validations is None:
        validations = ValidationStore(registry.db).of_composition(c.id)
    job = c.job
    done = c.status == "succeeded"
    return CompositionRead(
        id=c.id,
        formula=c.formula,
        method=c.method,
        options=dict(c.options),
        status=c.status,
        progress=1.0 if done or job is None else job.progress,
        message="done" if done or job is None else job.message,
        error=c.error,
        operands=[
            OperandRead(position=o.position, skill=o.skill, version=o.version) for o in c.operands
        ],
        product=None if c.product is None else dict(c.product),
        record=None if c.record is None else dict(c.record),
        policy=None if c.policy is None else PolicyRead(**vars(c.policy)),
        job=None if job is None else JobRead.of(job),
        validations=[ValidationRead.of(v) for v in validations],
        created_by=c.created_by,
        created_at=c.created_at,
        updated_at=c.updated_at,
        by_spec=None if c.by_spec is None else dict(c.by_spec),
    )


@router.post(
    "/compositions",
    status_code=202,
    response_model=CompositionSubmitted,
    responses={
        200: {"model": CompositionSubmitted, "description": "The same composition exists"},
        **error_responses(401, 403, 404, 409, 422),
    },
)
def create_composition(
    body: Annotated[CompositionCreate, Body()],
    request: Request,
    response: Response,
    registry: RegistryDep,
    token: WriteAccess,
) -> CompositionSubmitted:
    """Queue the composition of stored skills named by ``formula``, or of those found for
    ``spec`` over ``world`` (422 naming each part of the spec no stored skill serves, with the
    closest stored specs); nothing runs here."""
    from skillbank.workers.submit import submit_composition, submit_composition_by_spec

    validate = {} if body.validate_ is True else body.validate_ or None
    if body.spec is not None and body.world is not None:
        submission, _ = submit_composition_by_spec(
            registry,
            body.spec,
            body.world,
            method=body.method,
            extraction=body.extraction,
            options=body.options,
            validate=validate,
            created_by=_who(token),
        )
    else:
        submission = submit_composition(
            registry,
            body.formula or "",
            method=body.method,
            extraction=body.extraction,
            options=body.options,
            validate=validate,
            created_by=_who(token),
        )
    if submission.queued or submission.validation is not None:
        wake_executor(request)
    composition = submission.composition
    response.status_code = 202 if submission.queued else 200
    response.headers["Location"] = f"{request.url.path}/{composition.id}"
    validation = submission.validation
    return CompositionSubmitted(
        queued=submission.queued,
        composition=composition_read(registry, composition),
        job=None if composition.job is None else JobRead.of(composition.job),
        validation=None if validation is None else ValidationRead.of(validation),
    )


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


def _product_documents(registry: Registry, c: CompositionInfo) -> dict[str, Any]:
    from skillbank.compose.query import parse_query

    query = parse_query(c.formula)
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
        "acceptance": query.acceptance_text(),
        "components": components,
        "summary": None if c.product is None else dict(c.product),
    }


def _product_dot(documents: dict[str, Any]) -> str:
    import math

    from skillbank.automata import FSPA, Acceptance, product

    fspas = [FSPA.from_json(c["fspa"]) for c in documents["components"]]
    bound = math.prod(f.n_states for f in fspas)
    if bound > MAX_DOT_STATES:
        raise ConfigError(
            f"the product may have {bound} states; only products of at most "
            f"{MAX_DOT_STATES} are drawn (its JSON is served without format=dot)"
        )
    return product(fspas, Acceptance.parse(documents["acceptance"])).to_dot()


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
    documents = _product_documents(registry, CompositionStore(registry).get(composition_id))
    if format == "json":
        return JSONResponse(documents)
    return PlainTextResponse(_product_dot(documents), media_type="text/vnd.graphviz")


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
