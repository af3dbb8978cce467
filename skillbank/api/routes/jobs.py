"""Jobs: ``GET /jobs/{id}`` for any job, ``GET /jobs`` (the executor is the app's:
:mod:`skillbank.api.executor`)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query

from skillbank.api.deps import ReadAccess, RegistryDep
from skillbank.api.errors import error_responses
from skillbank.api.schemas import ID_PATTERN, JobPage, JobRead, JobStatus
from skillbank.registry.jobs import JobStore

IdPath = Annotated[str, Path(pattern=ID_PATTERN, description="A job id (UUID)")]


router = APIRouter(tags=["jobs"])


@router.get("/jobs/{job_id}", response_model=JobRead, responses=error_responses(401, 403, 404, 422))
def get_job(job_id: IdPath, registry: RegistryDep, _token: ReadAccess) -> JobRead:
    """A job: queued, running (with progress and message), succeeded (result) or failed."""
    return JobRead.of(JobStore(registry.db).get(job_id))


@router.get("/jobs", response_model=JobPage, responses=error_responses(401, 403, 422))
def list_jobs(
    registry: RegistryDep,
    _token: ReadAccess,
    status: Annotated[JobStatus | None, Query()] = None,
    kind: Annotated[str | None, Query(pattern=r"^[a-z][a-z0-9_.]{0,31}$")] = None,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
) -> JobPage:
    """Jobs, newest first, filtered by status and kind."""
    jobs = JobStore(registry.db).list(status=status, kind=kind, offset=offset, limit=limit)
    return JobPage(data=[JobRead.of(j) for j in jobs])
