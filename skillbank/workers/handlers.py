"""Job handlers by kind, and the context a handler runs in.

A handler is a function ``run(ctx) -> result`` (a JSON object stored as the job's result),
with an optional ``on_failure(registry, job, error)`` that records the failure where the
job's subject lives (a composition is marked failed with the reason). Progress reported
through :meth:`JobContext.progress` is written to the job and counts as a heartbeat (at most
every :data:`PROGRESS_EVERY_S` seconds: a report within that time of the last write waits for
the next one, or for the job's next heartbeat); it is also where a job past its deadline stops
(:mod:`skillbank.budget`).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from skillbank import budget
from skillbank.errors import JobError
from skillbank.registry import Registry
from skillbank.registry.jobs import JobInfo, JobStore

Result = Mapping[str, Any]
#: Progress is written to the job at most this often (seconds); the latest report is kept.
PROGRESS_EVERY_S = 0.1


class JobAborted(JobError):
    """The job was taken away from this worker (failed by recovery, or cancelled); stop working
    on it."""

    code = "job_aborted"


@dataclass
class JobContext:
    """What a handler gets: the registry, its job and a progress reporter."""

    registry: Registry
    job: JobInfo
    worker_id: str
    lost: threading.Event = field(default_factory=threading.Event)
    _written_at: float | None = field(default=None, init=False, repr=False)
    _pending: tuple[float, str] | None = field(default=None, init=False, repr=False)
    # the job's thread reports, the heartbeat thread writes what is pending: one at a time,
    # so that a report kept back is never written after a later one
    _writing: threading.Lock = field(default_factory=threading.Lock, init=False, repr=False)

    @property
    def store(self) -> JobStore:
        """The job store of the registry's database."""
        return JobStore(self.registry.db)

    def progress(self, fraction: float, message: str = "") -> None:
        """Record progress (``fraction`` in [0, 1]); raise :class:`JobAborted` if lost, and
        :class:`~skillbank.errors.WorkLimitError` past the job's deadline.

        The first report is written at once, later ones when :data:`PROGRESS_EVERY_S` has
        passed since the last write; one in between is kept and written by the next report
        past that time or by the next heartbeat (:meth:`beat`), whichever comes first.
        """
        self.check()
        budget.check_time()
        with self._writing:
            now = time.monotonic()
            if self._written_at is not None and now - self._written_at < PROGRESS_EVERY_S:
                self._pending = (fraction, message)
                return
            self._pending = None
            self._written_at = now
            if not self.store.heartbeat(self.job.id, self.worker_id, fraction, message):
                self.lost.set()
        self.check()

    def beat(self) -> bool:
        """Heartbeat, with the progress report not written yet if there is one; False once the
        job no longer belongs to this worker."""
        with self._writing:
            pending, self._pending = self._pending, None
            fraction, message = pending if pending is not None else (None, None)
            return self.store.heartbeat(self.job.id, self.worker_id, fraction, message)

    def check(self) -> None:
        """Raise :class:`JobAborted` when the job no longer belongs to this worker."""
        if self.lost.is_set():
            raise JobAborted(f"job {self.job.id} was taken from worker {self.worker_id}")


@dataclass(frozen=True)
class Handler:
    """How to run jobs of one kind, and how to record their failure.

    ``seconds`` names the :class:`~skillbank.budget.WorkLimits` field that bounds one job's
    wall-clock time (``job_seconds``; a training has ``training_seconds``), its setting
    ``SKILLBANK_<FIELD>``. ``resume`` says whether a job whose worker was lost is queued
    again (to resume where it stopped) rather than failed; a handler without it fails such a
    job, once and for all.
    """

    run: Callable[[JobContext], Result]
    on_failure: Callable[[Registry, JobInfo, str], None] | None = None
    seconds: str = "job_seconds"
    resume: Callable[[Registry, JobInfo, str], bool] | None = None


Handlers = Mapping[str, Handler]


def default_handlers() -> dict[str, Handler]:
    """The handlers of skillbank's own job kinds (``composition``, ``validation``,
    ``training``, ``skill_exact``)."""
    # the jobs import torch and the worlds; a server that runs no job starts without them
    from skillbank.workers.composition_job import COMPOSITION_HANDLER  # noqa: PLC0415
    from skillbank.workers.skill_exact_job import SKILL_EXACT_HANDLER  # noqa: PLC0415
    from skillbank.workers.training_job import TRAINING_HANDLER  # noqa: PLC0415
    from skillbank.workers.validation_job import VALIDATION_HANDLER  # noqa: PLC0415

    return {
        "composition": COMPOSITION_HANDLER,
        "validation": VALIDATION_HANDLER,
        "training": TRAINING_HANDLER,
        "skill_exact": SKILL_EXACT_HANDLER,
    }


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
