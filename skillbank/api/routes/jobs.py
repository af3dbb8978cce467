"""Jobs: ``GET /jobs/{id}`` for any job (``?wait=S`` to wait up to ``S`` seconds for it to
finish: :mod:`skillbank.api.waiting`), ``GET /jobs`` (the executor is the app's:
:mod:`skillbank.api.executor`)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Request
from fastapi.concurrency import run_in_threadpool

from skillbank.api.deps import ReadAccess, RegistryDep
from skillbank.api.errors import error_responses
from skillbank.api.schemas import ID_PATTERN, JobPage, JobRead, JobStatus
from skillbank.api.waiting import MAX_JOB_WAIT_S, JobEvents, wait_for_job
from skillbank.registry.jobs import JobStore

IdPath = Annotated[str, Path(pattern=ID_PATTERN, description="A job id (UUID)")]


router = APIRouter(tags=["jobs"])


@router.get("/jobs/{job_id}", response_model=JobRead, responses=error_responses(401, 403, 404, 422))
async def get_job(
    job_id: IdPath,
    request: Request,
    registry: RegistryDep,
    _token: ReadAccess,
    wait: Annotated[
        float,
        Query(
            ge=0,
            le=MAX_JOB_WAIT_S,
            description="Seconds to wait for the job to finish before answering (at most "
            f"{MAX_JOB_WAIT_S:g}): the answer comes as soon as it has succeeded, failed or been "
            "cancelled, else with its state once the wait is over. 0 (the default): at once.",
        ),
    ] = 0.0,
) -> JobRead:
    """A job: queued, running (with progress and message), succeeded (result), failed (the
    reason) or cancelled."""
    store = JobStore(registry.db)
    if wait <= 0:
        return JobRead.of(await run_in_threadpool(store.get, job_id))
    events: JobEvents = request.app.state.job_events
    return JobRead.of(await wait_for_job(events, store, job_id, wait))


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
