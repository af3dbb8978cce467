"""Validations: queue the validation of a composition or a skill version; read its report.

``POST /validations`` answers ``202`` with the validation and its job; the job rolls the
policy out in its world (see :mod:`skillbank.compose.validate`) and stores the report, which
``GET /validations/{id}`` (and the composition's own ``GET``) then show.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path, Request, Response

from skillbank.api.deps import ReadAccess, RegistryDep, WriteAccess, principal
from skillbank.api.errors import error_responses
from skillbank.api.executor import wake_executor
from skillbank.api.schemas import ID_PATTERN, ValidationCreate, ValidationRead
from skillbank.registry.validations import ValidationStore

router = APIRouter(tags=["validations"])

ValidationPath = Annotated[str, Path(pattern=ID_PATTERN, description="A validation id")]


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
    # imported on first use: checking options imports torch, which the server starts without
    from skillbank.api.submit import submit_validation  # noqa: PLC0415

    validation = submit_validation(
        registry,
        options=body.options(),
        composition_id=body.composition_id,
        skill=body.skill,
        version=body.version,
        created_by=principal(token),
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
