"""Models of the work the API queues: jobs, validations and compositions."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any, Literal, Self

from pydantic import Field, model_validator

from skillbank.api.schemas.base import (
    ID_PATTERN,
    SKILL_NAME_PATTERN,
    VERSION_REF_PATTERN,
    WORLD_ID_PATTERN,
    JobStatus,
    Model,
    model_with,
)
from skillbank.bounds import MAX_DB_INT
from skillbank.methods import Method
from skillbank.registry.compositions import CompositionInfo
from skillbank.registry.meaning import MAX_SPEC_CHARS
from skillbank.registry.validations import ValidationInfo


class JobRead(Model):
    """A background job: its status, progress and, once finished, its result or error."""

    id: str
    kind: str = Field(examples=["composition", "validation", "training"])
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


class JobPage(Model):
    """Jobs, newest first."""

    data: list[JobRead]


class ValidationCreate(Model):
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


class ValidationRead(Model):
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
        return model_with(cls, value, progress=value.job.progress)


class CompositionCreate(Model):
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
    temporal: bool = Field(
        default=False,
        description="With `spec`: when no Boolean combination of stored skills has its "
        "language, compose along the spec's own automaton (exact reuse of stored states "
        "where their residual languages agree, options elsewhere)",
    )
    dry_run: bool = Field(
        default=False,
        description="With `spec`: return the plan (which stored skills serve which states, "
        "exact or option) without storing or composing anything",
    )

    @model_validator(mode="after")
    def _formula_or_spec(self) -> CompositionCreate:
        if (self.formula is None) == (self.spec is None):
            raise ValueError("give exactly one of formula and spec")
        if (self.spec is None) != (self.world is None):
            raise ValueError("spec and world go together")
        if self.spec is None and (self.temporal or self.dry_run):
            raise ValueError("temporal and dry_run go with spec")
        return self


class CompositionPlanRead(Model):
    """A dry run of ``POST /compositions`` by spec: the plan, nothing stored or queued."""

    dry_run: bool = Field(default=True, description="Always true: nothing was composed")
    mode: str = Field(description="`boolean` (a product of stored skills) or `temporal`")
    plan: dict[str, Any] = Field(
        description="Boolean: the query, its skills and the proof; temporal: every state of "
        "the spec's automaton with its kind (exact, option, final, trap, unserved), the stored "
        "skills serving it and the guarantee it has"
    )


class OperandRead(Model):
    """Component ``position`` of the product: a pinned skill version."""

    position: int
    skill: str
    version: int
    references: list[str] | None = Field(
        default=None,
        description="The references the request wrote for it (`reach`, `reach@production`, "
        "`reach@3`; several when more than one resolved to this version); null when they "
        "were not recorded",
        examples=[["reach", "reach@production"]],
    )


class ReferenceRead(Model):
    """A reference as the request wrote it, the version it resolved to when composed and the
    one it resolves to now (resolved again at every read)."""

    reference: str = Field(examples=["reach@production"])
    skill: str
    position: int = Field(description="The component (operand position) it resolved to")
    was: int = Field(description="The version it resolved to when composed")
    now: int | None = Field(
        description="The version it resolves to now; null when it resolves to none (`reason`)"
    )
    now_archived: bool = Field(
        default=False, description="The version it names now is archived (composing it is refused)"
    )
    moved: bool = Field(description="`now` is not `was`: the composition is stale")
    reason: str | None = Field(
        default=None, description="Why it resolves to no version, or what is wrong with `now`"
    )


class VersionRefRead(Model):
    """Version ``version`` of skill ``name``."""

    name: str
    version: int


class PolicyRead(Model):
    """The stored composed-policy zip (download it from ``.../policy``)."""

    sha256: str
    size: int
    filename: str


class CompositionRead(Model):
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
    written_formula: str | None = Field(
        default=None,
        description="The query as the request that created the composition wrote it "
        "(references unpinned); null when it was not recorded",
        examples=["traverse & interrupt@production | reach@3"],
    )
    references: list[ReferenceRead] | None = Field(
        default=None,
        description="Every reference as written, with the version it resolved to then and "
        "now; null when the references were not recorded (compositions stored before)",
    )
    stale: bool | None = Field(
        default=None,
        description="Some reference resolves to another version now (a newer `latest`, a "
        "moved alias); null when the references were not recorded. Nothing is recomposed by "
        "itself: `POST .../recompose` does",
    )
    moved: list[ReferenceRead] = Field(
        default_factory=list, description="The references that resolve to another version now"
    )
    stale_note: str = Field(default="", description="Whether it is stale and why, in words")
    recomposed_from: str | None = Field(
        default=None, description="The composition this one composed again (`.../recompose`)"
    )
    recomposed_as: list[str] = Field(
        default_factory=list,
        description="The compositions that composed this one's references again, oldest first",
    )
    finetuned: list[VersionRefRead] = Field(
        default_factory=list,
        description="The skill versions fine-tuned from this composition (their "
        "`finetuned_from`), oldest first",
    )

    @classmethod
    def of_with(cls, c: CompositionInfo, validations: Sequence[ValidationInfo]) -> Self:
        """From a composition and its validations; progress and message are its job's."""
        live = c.status != "succeeded" and c.job is not None
        return model_with(
            cls,
            c,
            progress=c.job.progress if live and c.job is not None else 1.0,
            message=c.job.message if live and c.job is not None else "done",
            validations=[ValidationRead.of(v) for v in validations],
        )


class RecomposeCreate(Model):
    """Body of ``POST /compositions/{id}/recompose`` (optional): whether to validate the new
    composition's policy, as ``POST /compositions`` takes it."""

    validate_: bool | dict[str, Any] | None = Field(
        default=None,
        alias="validate",
        description="Validate the policy once composed: `true`, or validation options "
        "(episodes, seed, threshold, sprt, ...)",
    )


class CompositionSubmitted(Model):
    """The answer to ``POST /compositions``: ``queued`` says whether a job was queued."""

    queued: bool
    composition: CompositionRead
    job: JobRead | None
    validation: ValidationRead | None = None


class CompositionPage(Model):
    """Compositions, newest first, and their total count."""

    data: list[CompositionRead]
    count: int


class ValidationPage(Model):
    """Validations of a composition or a skill version, newest first, and their total count."""

    data: list[ValidationRead]
    count: int
