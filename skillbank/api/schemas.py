"""Request and response models of the REST API, in one place (shared with :mod:`skillbank.client`).

Every response model is read from the registry's frozen domain values by attribute
(``from_attributes``): ``SkillVersionRead.of(version)`` takes each field from the attribute of
the same name, nested values included, so a field added to a domain value and to its model
needs no copying code. The few fields a domain value does not carry itself (a composition's
progress is its job's) are given by the ``of`` that needs them.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Annotated, Any, Literal, Self, TypeVar

from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, ConfigDict, Field, model_validator

from skillbank.bounds import MAX_DB_INT
from skillbank.methods import Method
from skillbank.registry.compositions import CompositionInfo
from skillbank.registry.domain import Skill, SkillVersion, World
from skillbank.registry.meaning import MAX_SPEC_CHARS
from skillbank.registry.validations import ValidationInfo

#: Patterns of path and query parameters (restricting them keeps control characters out).
SKILL_NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,63}$"
ALIAS_PATTERN = r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$"
#: A version number has at most as many digits as MAX_DB_INT; its value is checked where it is
#: read (:func:`skillbank.bounds.db_int`), so that a longer number never reaches a query.
VERSION_REF_PATTERN = (
    rf"^(latest|[1-9][0-9]{{0,{len(str(MAX_DB_INT)) - 1}}}|[A-Za-z][A-Za-z0-9_\-]{{0,63}})$"
)
WORLD_ID_PATTERN = r"^[A-Za-z0-9_./\-]{1,128}$"
PREDICATE_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]{0,127}$"
PREFIX_PATTERN = r"^[A-Za-z0-9_]{0,64}$"
#: Job, composition and validation ids (UUIDs).
ID_PATTERN = r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$"

JobStatus = Literal["queued", "running", "succeeded", "failed"]


_M = TypeVar("_M", bound="_Model")


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, from_attributes=True)

    @classmethod
    def of(cls, value: object) -> Self:
        """From a domain value: each field from its attribute of the same name."""
        return cls.model_validate(value)


class ErrorDetail(_Model):
    """What went wrong: a stable code, a human message and structured details."""

    code: str = Field(examples=["skill_not_found"])
    message: str
    details: dict[str, Any] = Field(default_factory=dict)


class ErrorResponse(_Model):
    """The shape of every error answer."""

    error: ErrorDetail


class HealthRead(_Model):
    """The registry is up, its database reachable and its schema at head."""

    status: Literal["ok"] = "ok"
    database: str = Field(description="Database backend (sqlite or postgresql)")
    schema_revision: str | None
    schema_head: str


class WorldRead(_Model):
    """A world skills can be registered for."""

    id: str
    description: str = ""
    signature: dict[str, Any]


class WorldPage(_Model):
    """Every known world."""

    data: list[WorldRead]
    count: int

    @classmethod
    def of_all(cls, worlds: Sequence[World]) -> WorldPage:
        """From domain values."""
        return cls(data=[WorldRead.of(w) for w in worlds], count=len(worlds))


class ModelSpecRead(_Model):
    """A critic's or actor's architecture description."""

    kind: str
    arch: dict[str, Any] = Field(default_factory=dict)


class ArtifactRead(_Model):
    """One file of a version's bundle."""

    role: str
    filename: str
    sha256: str
    size: int


class RegistrationWarning(_Model):
    """Something a registration did not refuse but should tell: ``equivalent_spec`` (another
    skill of the world has a spec of the same language)."""

    code: Literal["equivalent_spec"]
    message: str
    skill: str
    version: int
    spec: str


class SkillVersionRead(_Model):
    """A registered (immutable) skill version. Its FSPA is at ``.../fspa``."""

    name: str
    version: int
    version_label: str
    spec: str
    canonical_spec: str
    world_id: str
    observation_space: dict[str, Any]
    action_space: dict[str, Any]
    algorithm: str
    config: dict[str, Any]
    discount: float
    reward_mode: str
    critic: ModelSpecRead
    actor: ModelSpecRead | None
    training_record: dict[str, Any]
    predicates: list[str]
    bundle_sha256: str
    bundle_size: int
    created_at: datetime
    created_by: str | None
    archived: bool
    aliases: list[str]
    artifacts: list[ArtifactRead]
    fingerprint: str = Field(
        default="",
        description="sha256 of the spec's canonical minimal automaton: equal for specs of "
        "the same language over the same predicates",
    )
    warnings: list[RegistrationWarning] = Field(
        default_factory=list, description="Registration only: what it did not refuse"
    )


class VersionSummaryRead(_Model):
    """A version as listed under its skill."""

    version: int
    version_label: str
    created_at: datetime
    archived: bool
    bundle_sha256: str


class SkillRead(_Model):
    """A skill: its versions, aliases and latest (newest not archived) version."""

    name: str
    created_at: datetime
    latest: int | None
    spec: str
    world_ids: list[str]
    aliases: dict[str, int]
    versions: list[VersionSummaryRead]


class SkillPage(_Model):
    """One page of skills and the number matching the filters."""

    data: list[SkillRead]
    count: int


class SkillMatchRead(_Model):
    """A version found by meaning, and how its language relates to the asked spec's."""

    name: str
    version: int
    spec: str
    fingerprint: str
    relation: Literal["equivalent", "implies", "implied_by"]
    states_searched: int = Field(description="Pairs of states the exact check visited")


class SkillSearchPage(SkillPage):
    """Skills found by meaning (``equivalent_to``, ``implies``): the page of skills having a
    matching version, and the matching versions themselves (newest first)."""

    spec: str = Field(description="The asked spec, as parsed")
    world_id: str
    fingerprint: str = Field(description="The asked spec's language fingerprint")
    matches: list[SkillMatchRead]
    scanned: int = Field(description="Versions whose language was decided (``implies``)")
    truncated: bool = Field(description="More versions exist than ``implies`` scanned")


def render(model: BaseModel) -> bytes:
    """The body of the answer of a route returning ``model`` (its JSON dump in a
    :class:`JSONResponse`, which refuses NaN and writes UTF-8)."""
    return bytes(JSONResponse(model.model_dump(mode="json")).body)


def model_response(model: BaseModel) -> Response:
    """``model`` answered as :func:`render` writes it, without FastAPI validating it again.

    A route declaring ``response_model`` and returning the model has it validated and dumped
    a second time; the registry's hottest reads return this instead (the model is the same,
    so is the schema the route documents).
    """
    return Response(render(model), media_type="application/json")


def render_new_version(version: SkillVersion, skill: Skill) -> bytes:
    """What the reads of a new version answer: ``GET /skills/{name}/versions/{n}`` (and the
    registration's own 201), ``GET /skills/{name}`` and the ``GET /skills`` page holding it.

    The registry calls this before committing the version (its ``present``), so that a
    version is stored only if these answers can be written.
    """
    page = SkillPage(data=[SkillRead.of(skill)], count=1)
    return render(SkillVersionRead.of(version)) + render(page)


class AliasUpdate(_Model):
    """Body of ``PUT /skills/{name}/aliases/{alias}``."""

    version: Annotated[int, Field(ge=1, le=MAX_DB_INT)]


class JobRead(_Model):
    """A background job: its status, progress and, once finished, its result or error."""

    id: str
    kind: str = Field(examples=["composition", "validation"])
    status: JobStatus
    progress: float = Field(ge=0.0, le=1.0)
    message: str
    payload: dict[str, Any]
    result: dict[str, Any] | None
    error: str | None = Field(description="Why the job failed (the error, or `worker lost: ...`)")
    worker_id: str | None
    heartbeat_at: datetime | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime


class JobPage(_Model):
    """Jobs, newest first."""

    data: list[JobRead]


class ValidationCreate(_Model):
    """Body of ``POST /validations``: a composition, or a skill (and version), and the test."""

    composition_id: str | None = Field(default=None, pattern=ID_PATTERN)
    skill: str | None = Field(default=None, pattern=SKILL_NAME_PATTERN)
    version: str | None = Field(
        default=None, pattern=VERSION_REF_PATTERN, description="Number, alias or `latest`"
    )
    episodes: int = Field(default=200, ge=1, le=1_000_000)
    seed: int = Field(default=0, ge=0, le=MAX_DB_INT)
    threshold: float | None = Field(
        default=None, ge=0.0, le=1.0, description="Minimum success rate (on the lower bound)"
    )
    sprt: bool = Field(default=False, description="Stop early once Wald's test decides")
    interval: Literal["wilson", "clopper-pearson"] = "wilson"
    n_envs: int = Field(default=8, ge=1, le=256, description="Environments stepped together")

    @model_validator(mode="after")
    def _one_target(self) -> ValidationCreate:
        if (self.composition_id is None) == (self.skill is None):
            raise ValueError("give exactly one of composition_id or skill")
        if self.version is not None and self.skill is None:
            raise ValueError("version needs skill")
        return self

    def options(self) -> dict[str, Any]:
        """The :class:`skillbank.compose.validate.ValidationOptions` as JSON."""
        return self.model_dump(
            include={"episodes", "seed", "threshold", "sprt", "interval", "n_envs"}
        )


class ValidationRead(_Model):
    """A validation: its target, status (its job's), and once run its report."""

    id: str
    status: JobStatus
    progress: float = Field(ge=0.0, le=1.0)
    composition_id: str | None
    skill: str | None
    version: int | None
    options: dict[str, Any]
    passed: bool | None = Field(description="Against the threshold (None without one)")
    report: dict[str, Any] | None = Field(
        description="Success rate with its interval, lengths, failures, exact success, ..."
    )
    error: str | None
    job: JobRead
    created_by: str | None
    created_at: datetime
    updated_at: datetime

    @classmethod
    def of(cls, value: object) -> Self:
        """From a :class:`~skillbank.registry.validations.ValidationInfo`; progress is its job's."""
        assert isinstance(value, ValidationInfo)
        return _with(cls, value, progress=value.job.progress)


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
    status: JobStatus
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

    @classmethod
    def of_with(cls, c: CompositionInfo, validations: Sequence[ValidationInfo]) -> Self:
        """From a composition and its validations; progress and message are its job's."""
        live = c.status != "succeeded" and c.job is not None
        return _with(
            cls,
            c,
            progress=c.job.progress if live and c.job is not None else 1.0,
            message=c.job.message if live and c.job is not None else "done",
            validations=[ValidationRead.of(v) for v in validations],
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


def _with(cls: type[_M], value: object, **given: Any) -> _M:
    """``cls`` from ``value``'s attributes, the fields in ``given`` taken from there instead."""
    fields = {
        name: given[name] if name in given else getattr(value, name) for name in cls.model_fields
    }
    return cls.model_validate(fields)
