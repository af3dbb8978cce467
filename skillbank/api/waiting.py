"""Waiting for a job in a request: ``GET /jobs/{id}?wait=S`` answers once the job has finished
(succeeded, failed or cancelled), or after ``S`` seconds (at most :data:`MAX_JOB_WAIT_S`) with
its state then.

The app's executor tells :class:`JobEvents` when it has finished a job (its outcome stored), and
the waiting requests read the job again at once. Jobs run elsewhere (``skillbank worker``
processes, another server) send no such word: a waiting request reads its job again every
:data:`RECHECK_S` seconds, so it sees them finish that much later at most. A wait holds no
thread and no database connection while it waits; the app's shutdown ends every wait.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress

from fastapi.concurrency import run_in_threadpool

from skillbank.registry.jobs import FINISHED, JobInfo, JobStore

#: The longest wait a request may ask for, in seconds.
MAX_JOB_WAIT_S = 30.0
#: While waiting, the job is read again this often (for jobs that other processes run).
RECHECK_S = 0.5


class JobEvents:
    """Wakes the requests that wait for a job when this process has finished it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._waiting: dict[str, set[tuple[asyncio.AbstractEventLoop, asyncio.Event]]] = {}
        self._closed = False

    @property
    def closed(self) -> bool:
        """True once the app shuts down: waits end at once."""
        return self._closed

    def waiting(self, job_id: str) -> int:
        """How many requests wait for ``job_id`` now."""
        with self._lock:
            return len(self._waiting.get(job_id, ()))

    def finished(self, job_id: str) -> None:
        """Job ``job_id`` has finished (called from any thread): wake its waiting requests."""
        with self._lock:
            waiters = list(self._waiting.get(job_id, ()))
        _wake(waiters)

    def close(self) -> None:
        """End every wait, now and from now on (the app is shutting down)."""
        with self._lock:
            self._closed = True
            waiters = [w for group in self._waiting.values() for w in group]
        _wake(waiters)

    @contextmanager
    def watch(self, job_id: str) -> Iterator[asyncio.Event]:
        """An event set when ``job_id`` finishes (or the app shuts down) while the block runs;
        to be used on the event loop's thread."""
        waiter = (asyncio.get_running_loop(), asyncio.Event())
        with self._lock:
            self._waiting.setdefault(job_id, set()).add(waiter)
            if self._closed:
                waiter[1].set()
        try:
            yield waiter[1]
        finally:
            with self._lock:
                group = self._waiting.get(job_id)
                if group is not None:
                    group.discard(waiter)
                    if not group:
                        del self._waiting[job_id]


def _wake(waiters: list[tuple[asyncio.AbstractEventLoop, asyncio.Event]]) -> None:
    for loop, event in waiters:
        # RuntimeError: that request's loop has closed, nobody waits there any more
        with suppress(RuntimeError):
            loop.call_soon_threadsafe(event.set)


async def wait_for_job(events: JobEvents, store: JobStore, job_id: str, seconds: float) -> JobInfo:
    """The job once it has finished, or as it is after ``seconds`` (or at the app's shutdown)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + min(max(seconds, 0.0), MAX_JOB_WAIT_S)
    with events.watch(job_id) as finished:  # watching before reading: no finish is missed
        while True:
            job = await run_in_threadpool(store.get, job_id)
            left = deadline - loop.time()
            if job.status in FINISHED or left <= 0 or events.closed:
                return job
            with suppress(TimeoutError):
                await asyncio.wait_for(finished.wait(), timeout=min(left, RECHECK_S))
            finished.clear()
