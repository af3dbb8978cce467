"""Validations: queue the validation of a composition or a skill version; read its report.

``POST /validations`` answers ``202`` with the validation and its job; the job rolls the
policy out in its world (see :mod:`skillbank.compose.validate`) and stores the report, which
``GET /validations/{id}`` (and the composition's own ``GET``) then show.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Body, Path, Request, Response
from pydantic import BaseModel, ConfigDict, Field, model_validator

from skillbank.api.deps import ReadAccess, RegistryDep, WriteAccess
from skillbank.api.errors import error_responses
from skillbank.api.routes.jobs import ID_PATTERN, JobRead, wake_executor
from skillbank.api.schemas import SKILL_NAME_PATTERN, VERSION_REF_PATTERN
from skillbank.bounds import MAX_DB_INT
from skillbank.registry import TokenInfo
from skillbank.registry.validations import ValidationInfo, ValidationStore

router = APIRouter(tags=["validations"])

ValidationPath = Annotated[str, Path(pattern=ID_PATTERN, description="A validation id")]


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True)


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
    status: Literal["queued", "running", "succeeded", "failed"]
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
    def of(cls, v: ValidationInfo) -> ValidationRead:
        """From a domain value."""
        return cls(
            id=v.id,
            status=v.status,
            progress=v.job.progress,
            composition_id=v.composition_id,
            skill=v.skill,
            version=v.version,
            options=dict(v.options),
            passed=v.passed,
            report=None if v.report is None else dict(v.report),
            error=v.error,
            job=JobRead.of(v.job),
            created_by=v.created_by,
            created_at=v.created_at,
            updated_at=v.updated_at,
        )


def _who(token: TokenInfo | None) -> str | None:
    return None if token is None else token.name or f"token:{token.id}"


@router.post(
    "/validations",
    status_code=202,
    response_model=ValidationRead,
    responses=error_responses(401, 403, 404, 409, 422),
)
def create_validation(
    body: Annotated[ValidationCreate, Body()],
    request: Request,
    response: Response,
    registry: RegistryDep,
    token: WriteAccess,
) -> ValidationRead:
    """Queue a validation in simulation; nothing runs here.

    409 while the composition's policy is not ready.
    """
    from skillbank.workers.submit import submit_validation

    validation = submit_validation(
        registry,
        options=body.options(),
        composition_id=body.composition_id,
        skill=body.skill,
        version=body.version,
        created_by=_who(token),
    )
    wake_executor(request)
    response.headers["Location"] = f"{request.url.path}/{validation.id}"
    return ValidationRead.of(validation)


@router.get(
    "/validations/{validation_id}",
    response_model=ValidationRead,
    responses=error_responses(401, 403, 404, 422),
)
def get_validation(
    validation_id: ValidationPath, registry: RegistryDep, _token: ReadAccess
) -> ValidationRead:
    """A validation and, once its job succeeded, its report."""
    return ValidationRead.of(ValidationStore(registry.db).get(validation_id))
