"""Validations: queue the validation of a composition or a skill version; read its report.

``POST /validations`` answers ``202`` with the validation and its job; the job rolls the
policy out in its world (see :mod:`skillbank.compose.validate`) and stores the report, which
``GET /validations/{id}`` (and the composition's own ``GET``) then show.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Path, Query, Request, Response

from skillbank.api.deps import ReadAccess, RegistryDep, WriteAccess, principal
from skillbank.api.errors import error_responses
from skillbank.api.executor import wake_executor
from skillbank.api.routes.params import NamePath, VersionPath
from skillbank.api.schemas import ID_PATTERN, ValidationCreate, ValidationPage, ValidationRead
from skillbank.registry.validations import ValidationInfo, ValidationStore

router = APIRouter(tags=["validations"])

ValidationPath = Annotated[str, Path(pattern=ID_PATTERN, description="A validation id")]
CompositionPath = Annotated[str, Path(pattern=ID_PATTERN, description="A composition id")]
Offset = Annotated[int, Query(ge=0, le=1_000_000)]
Limit = Annotated[int, Query(ge=1, le=200)]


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


def _page(found: tuple[tuple[ValidationInfo, ...], int]) -> ValidationPage:
    items, count = found
    return ValidationPage(data=[ValidationRead.of(v) for v in items], count=count)


@router.get(
    "/skills/{name}/versions/{version}/validations",
    response_model=ValidationPage,
    responses=error_responses(401, 403, 404, 422),
)
def list_version_validations(
    name: NamePath,
    version: VersionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    offset: Offset = 0,
    limit: Limit = 50,
) -> ValidationPage:
    """A skill version's validations, newest first; paginated as ``GET /skills``."""
    version_id = registry.get_version(name, version).id
    return _page(ValidationStore(registry.db).page_of_version(version_id, offset, limit))


@router.get(
    "/compositions/{composition_id}/validations",
    response_model=ValidationPage,
    responses=error_responses(401, 403, 404, 422),
)
def list_composition_validations(
    composition_id: CompositionPath,
    registry: RegistryDep,
    _token: ReadAccess,
    offset: Offset = 0,
    limit: Limit = 50,
) -> ValidationPage:
    """A composition's validations, newest first; paginated as ``GET /compositions``. (The
    composition's own read lists them all inline, oldest first.)"""
    store = ValidationStore(registry.db)
    return _page(store.page_of_composition(composition_id, offset, limit))
