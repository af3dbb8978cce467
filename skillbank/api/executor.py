"""The app's job executor: started and stopped by the app's lifespan, woken by submissions.

:func:`executor_lifespan` starts the executor ``settings.executor`` names when the app starts
(``settings.workers`` in-process workers, or Ray; none with ``workers = 0``, when separate
``skillbank worker`` processes run the jobs) and stops it with the app. Routes that queue
work call :func:`wake_executor` so that a job starts without waiting for the next poll; the
executor tells the app's :class:`~skillbank.api.waiting.JobEvents` when a job has finished, so
that requests waiting for it (``GET /jobs/{id}?wait=S``) answer at once. Between the start and
the first request the app warms up (:mod:`skillbank.api.warmup`).
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool

from skillbank.api.waiting import JobEvents
from skillbank.api.warmup import warm_up_within
from skillbank.workers import make_executor

logger = logging.getLogger(__name__)


def wake_executor(request: Request) -> None:
    """Tell the app's executor (if it runs one) that a job was queued."""
    executor = getattr(request.app.state, "executor", None)
    if executor is not None:
        executor.wake()


@asynccontextmanager
async def executor_lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Run the app's executor for as long as the app runs (unless one was set already)."""
    state = app.state
    events = state.job_events = JobEvents()  # fresh for each run of the app

    def finished(job_id: str) -> None:
        state.job_events.finished(job_id)

    given = getattr(state, "executor", None)
    if given is not None:
        given.on_finished(finished)
        try:
            yield
        finally:
            events.close()
        return
    settings, registry = state.settings, state.registry
    executor = make_executor(settings, registry) if settings.workers > 0 else None
    if executor is not None:
        executor.on_finished(finished)
        await run_in_threadpool(executor.start)
        logger.info("started the %s executor", executor.kind)
    state.executor = executor
    try:
        # the routes import the submissions' module on first use (a server without workers
        # starts without torch); one that runs jobs has loaded it, and its warm-up imports it
        await warm_up_within(app, settings.warm_up_seconds, runs_jobs=executor is not None)
        yield
    finally:
        events.close()
        state.executor = None
        if executor is not None:
            await run_in_threadpool(executor.stop)
