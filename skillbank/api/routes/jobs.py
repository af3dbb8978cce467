"""Jobs: ``GET /jobs/{id}`` for any job, ``GET /jobs``; and the app's job executor.

The router's lifespan starts the executor ``settings.executor`` names when the app starts
(``settings.workers`` in-process workers, or Ray; none with ``workers = 0``, when separate
``skillbank worker`` processes run the jobs) and stops it with the app. Routes that queue
work call :func:`wake_executor` so that a job starts without waiting for the next poll.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Mapping
from contextlib import asynccontextmanager
from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, FastAPI, Path, Query, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from skillbank.api.deps import ReadAccess, RegistryDep
from skillbank.api.errors import error_responses
from skillbank.registry.jobs import JobInfo, JobStore

logger = logging.getLogger(__name__)

ID_PATTERN = r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$"
IdPath = Annotated[str, Path(pattern=ID_PATTERN, description="A job id (UUID)")]
JobStatus = Literal["queued", "running", "succeeded", "failed"]


class JobRead(BaseModel):
    """A background job: its status, progress and, once finished, its result or error."""

    model_config = ConfigDict(frozen=True)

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

    @classmethod
    def of(cls, job: JobInfo) -> JobRead:
        """From a domain value."""
        return cls(
            id=job.id,
            kind=job.kind,
            status=job.status,
            progress=job.progress,
            message=job.message,
            payload=_plain(job.payload),
            result=None if job.result is None else _plain(job.result),
            error=job.error,
            worker_id=job.worker_id,
            heartbeat_at=job.heartbeat_at,
            created_at=job.created_at,
            started_at=job.started_at,
            finished_at=job.finished_at,
            updated_at=job.updated_at,
        )


class JobPage(BaseModel):
    """Jobs, newest first."""

    model_config = ConfigDict(frozen=True)

    data: list[JobRead]


def _plain(value: Mapping[str, Any]) -> dict[str, Any]:
    return dict(value)


def wake_executor(request: Request) -> None:
    """Tell the app's executor (if it runs one) that a job was queued."""
    executor = getattr(request.app.state, "executor", None)
    if executor is not None:
        executor.wake()


@asynccontextmanager
async def executor_lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Run the app's executor for as long as the app runs (unless one was set already)."""
    state = app.state
    if getattr(state, "executor", None) is not None:
        yield
        return
    from skillbank.workers import make_executor

    settings, registry = state.settings, state.registry
    executor = make_executor(settings, registry) if settings.workers > 0 else None
    if executor is not None:
        await run_in_threadpool(executor.start)
        logger.info("started the %s executor", executor.kind)
    state.executor = executor
    try:
        yield
    finally:
        state.executor = None
        if executor is not None:
            await run_in_threadpool(executor.stop)


router = APIRouter(tags=["jobs"], lifespan=executor_lifespan)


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
