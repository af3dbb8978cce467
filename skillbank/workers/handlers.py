"""Job handlers by kind, and the context a handler runs in.

A handler is a function ``run(ctx) -> result`` (a JSON object stored as the job's result),
with an optional ``on_failure(registry, job, error)`` that records the failure where the
job's subject lives (a composition is marked failed with the reason). Progress reported
through :meth:`JobContext.progress` is written to the job and counts as a heartbeat; it is
also where a job past its deadline stops (:mod:`skillbank.budget`).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from skillbank import budget
from skillbank.errors import JobError
from skillbank.registry import Registry
from skillbank.registry.jobs import JobInfo, JobStore

Result = Mapping[str, Any]


class JobAborted(JobError):
    """The job was taken away from this worker (failed by recovery); stop working on it."""

    code = "job_aborted"


@dataclass
class JobContext:
    """What a handler gets: the registry, its job and a progress reporter."""

    registry: Registry
    job: JobInfo
    worker_id: str
    lost: threading.Event = field(default_factory=threading.Event)

    @property
    def store(self) -> JobStore:
        """The job store of the registry's database."""
        return JobStore(self.registry.db)

    def progress(self, fraction: float, message: str = "") -> None:
        """Record progress (``fraction`` in [0, 1]); raise :class:`JobAborted` if lost, and
        :class:`~skillbank.errors.WorkLimitError` past the job's deadline."""
        self.check()
        budget.check_time()
        if not self.store.heartbeat(self.job.id, self.worker_id, fraction, message):
            self.lost.set()
        self.check()

    def check(self) -> None:
        """Raise :class:`JobAborted` when the job no longer belongs to this worker."""
        if self.lost.is_set():
            raise JobAborted(f"job {self.job.id} was taken from worker {self.worker_id}")


@dataclass(frozen=True)
class Handler:
    """How to run jobs of one kind, and how to record their failure."""

    run: Callable[[JobContext], Result]
    on_failure: Callable[[Registry, JobInfo, str], None] | None = None


Handlers = Mapping[str, Handler]


def default_handlers() -> dict[str, Handler]:
    """The handlers of skillbank's own job kinds (``composition``, ``validation``)."""
    # the jobs import torch and the worlds; a server that runs no job starts without them
    from skillbank.workers.composition_job import COMPOSITION_HANDLER  # noqa: PLC0415
    from skillbank.workers.validation_job import VALIDATION_HANDLER  # noqa: PLC0415

    return {"composition": COMPOSITION_HANDLER, "validation": VALIDATION_HANDLER}


def json_safe(value: Any) -> Any:
    """``value`` as plain JSON for the database: tuples as lists, numpy scalars as numbers,
    non-finite floats as None (PostgreSQL's JSONB has no NaN or infinity)."""
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist") and callable(value.tolist):  # numpy arrays and scalars
        return json_safe(value.tolist())
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return str(value)
