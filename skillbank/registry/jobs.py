"""The job store: background work queued, claimed, tracked and finished in the database.

A job is ``queued`` -> ``running`` -> ``succeeded`` | ``failed``, never lost, or ``cancelled``
while queued or running:

* :meth:`JobStore.claim` hands the oldest queued job to exactly one worker. PostgreSQL locks
  the candidate row with ``SELECT ... FOR UPDATE SKIP LOCKED`` (concurrent claimers skip it
  and take the next one); SQLite serialises writers (``BEGIN IMMEDIATE``) and the update is
  guarded by ``status = 'queued'`` with a row-count check all the same.
* Every write a worker makes afterwards (heartbeat, progress, success, failure) is guarded by
  ``status = 'running' AND worker_id = <its id>``: a job recovered from a worker believed
  dead is never overwritten by that worker if it turns out to be alive.
* :meth:`JobStore.recover` fails running jobs whose heartbeat is older than a bound
  ("worker lost: ..."); :meth:`JobStore.mark_lost` fails given jobs of workers known dead.
* :meth:`JobStore.cancel` ends a queued or running job as ``cancelled``: a queued one is never
  claimed, and the worker of a running one loses it (its next heartbeat or progress report
  finds the job no longer running, :class:`~skillbank.workers.JobAborted`) and stops without
  writing anything. A finished job (cancelled included) is never written again.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any, cast

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import ConfigError, NotFoundError, close_matches
from skillbank.registry.db import Database
from skillbank.registry.models import JOB_STATUSES, JobRow, utcnow
from skillbank.registry.queries import aware

logger = logging.getLogger(__name__)

__all__ = ["FINISHED", "JOB_STATUSES", "SKILL_EXACT_JOB", "JobInfo", "JobStore"]

#: The statuses of a finished job: none of them is ever written again.
FINISHED = frozenset({"succeeded", "failed", "cancelled"})
#: The kind of the job a registration queues to compute the skill's own exact figures
#: (:mod:`skillbank.workers.skill_exact_job`) on a world with a known model.
SKILL_EXACT_JOB = "skill_exact"
_MAX_MESSAGE = 2000
_MAX_ERROR = 20_000


@dataclass(frozen=True)
class JobInfo:
    """A job as stored (a frozen copy; never an ORM row)."""

    id: str
    kind: str
    status: str
    progress: float
    message: str
    payload: Mapping[str, Any]
    result: Mapping[str, Any] | None
    error: str | None
    worker_id: str | None
    heartbeat_at: datetime | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime

    @property
    def done(self) -> bool:
        """Whether the job has finished (succeeded, failed or cancelled)."""
        return self.status in FINISHED


def _opt(ts: datetime | None) -> datetime | None:
    return None if ts is None else aware(ts)


def job_to_domain(row: JobRow) -> JobInfo:
    """A job row as a frozen value."""
    return JobInfo(
        id=row.id,
        kind=row.kind,
        status=row.status,
        progress=float(row.progress),
        message=row.message,
        payload=dict(row.payload),
        result=None if row.result is None else dict(row.result),
        error=row.error,
        worker_id=row.worker_id,
        heartbeat_at=_opt(row.heartbeat_at),
        created_at=aware(row.created_at),
        started_at=_opt(row.started_at),
        finished_at=_opt(row.finished_at),
        updated_at=aware(row.updated_at),
    )


def _fraction(value: float) -> float:
    # the table's check constraint wants [0, 1]; NaN becomes 0
    return min(max(float(value), 0.0), 1.0) if value == value else 0.0


def _rowcount(result: sa.Result[Any]) -> int:
    # UPDATE results are cursor results; Session.execute is typed with the general Result
    return int(cast("sa.CursorResult[Any]", result).rowcount)


def _running_by(job_id: str, worker_id: str) -> sa.ColumnElement[bool]:
    return sa.and_(JobRow.id == job_id, JobRow.status == "running", JobRow.worker_id == worker_id)


class JobStore:
    """Jobs over one :class:`Database`."""

    def __init__(self, db: Database) -> None:
        self.db = db

    # -- creation and reads ---------------------------------------------------------------

    @staticmethod
    def add(session: Session, kind: str, payload: Mapping[str, Any]) -> JobRow:
        """Insert a queued job in the caller's transaction (so it commits with related rows)."""
        if not kind or len(kind) > 32:
            raise ConfigError(f"job kind must be 1 to 32 characters, got {kind!r}")
        now = utcnow()
        row = JobRow(
            id=str(uuid.uuid4()),
            kind=kind,
            status="queued",
            progress=0.0,
            message="queued",
            payload=dict(payload),
            created_at=now,
            updated_at=now,
        )
        session.add(row)
        session.flush()
        return row

    def create(self, kind: str, payload: Mapping[str, Any]) -> JobInfo:
        """Queue a job of ``kind`` with a JSON ``payload``."""
        with self.db.session(write=True) as s:
            return job_to_domain(self.add(s, kind, payload))

    def get(self, job_id: str) -> JobInfo:
        """A job by id; :class:`NotFoundError` otherwise."""
        with self.db.session() as s:
            row = s.get(JobRow, job_id)
            if row is None:
                raise NotFoundError(f"no job {job_id!r}", job_id=job_id)
            return job_to_domain(row)

    def list(
        self,
        *,
        status: str | None = None,
        kind: str | None = None,
        offset: int = 0,
        limit: int = 50,
    ) -> tuple[JobInfo, ...]:
        """Jobs, newest first, filtered by status and kind."""
        if status is not None and status not in JOB_STATUSES:
            hint = close_matches(status, JOB_STATUSES)
            raise ConfigError(f"unknown job status {status!r}", close_matches=hint)
        query = (
            sa.select(JobRow)
            .order_by(JobRow.created_at.desc(), JobRow.id)
            .offset(offset)
            .limit(limit)
        )
        if status is not None:
            query = query.where(JobRow.status == status)
        if kind is not None:
            query = query.where(JobRow.kind == kind)
        with self.db.session() as s:
            return tuple(job_to_domain(r) for r in s.execute(query).scalars())

    def count(self, status: str) -> int:
        """How many jobs have ``status``."""
        with self.db.session() as s:
            query = sa.select(sa.func.count()).select_from(JobRow).where(JobRow.status == status)
            return int(s.execute(query).scalar_one())

    # -- the worker's side ----------------------------------------------------------------

    def claim(self, worker_id: str, kinds: Sequence[str] | None = None) -> JobInfo | None:
        """Atomically take the oldest queued job (of ``kinds``) for ``worker_id``; None if none.

        Two claimers never get the same job: see the module docstring.
        """
        candidate = sa.select(JobRow.id).where(JobRow.status == "queued")
        if kinds is not None:
            candidate = candidate.where(JobRow.kind.in_(list(kinds)))
        candidate = candidate.order_by(JobRow.created_at, JobRow.id).limit(1)
        # an idle poll only reads: on SQLite a write transaction would take the database lock
        with self.db.session() as s:
            if s.execute(candidate).first() is None:
                return None
        with self.db.session(write=True) as s:
            if not self.db.is_sqlite:
                candidate = candidate.with_for_update(skip_locked=True)
            job_id = s.execute(candidate).scalar_one_or_none()
            if job_id is None:
                return None
            now = utcnow()
            updated = s.execute(
                sa.update(JobRow)
                .where(JobRow.id == job_id, JobRow.status == "queued")
                .values(
                    status="running",
                    worker_id=worker_id,
                    started_at=now,
                    heartbeat_at=now,
                    updated_at=now,
                    message="running",
                )
                .execution_options(synchronize_session=False)
            )
            if _rowcount(updated) != 1:  # taken meanwhile (cannot happen under the locks above)
                return None
            row = s.get(JobRow, job_id, populate_existing=True)
            return None if row is None else job_to_domain(row)

    def heartbeat(
        self,
        job_id: str,
        worker_id: str,
        progress: float | None = None,
        message: str | None = None,
    ) -> bool:
        """Record that ``worker_id`` still runs the job (and its progress); False if it no
        longer owns it (it was recovered as lost, or finished elsewhere)."""
        now = utcnow()
        values: dict[str, Any] = {"heartbeat_at": now, "updated_at": now}
        if progress is not None:
            values["progress"] = _fraction(progress)
        if message is not None:
            values["message"] = message[:_MAX_MESSAGE]
        with self.db.session(write=True) as s:
            result = s.execute(
                sa.update(JobRow).where(_running_by(job_id, worker_id)).values(**values)
            )
            return _rowcount(result) == 1

    def _finish(
        self,
        job_id: str,
        worker_id: str | None,
        values: dict[str, Any],
        *extra: sa.ColumnElement[bool],
    ) -> bool:
        now = utcnow()
        condition = (
            sa.and_(JobRow.id == job_id, JobRow.status.in_(("queued", "running")))
            if worker_id is None
            else _running_by(job_id, worker_id)
        )
        with self.db.session(write=True) as s:
            result = s.execute(
                sa.update(JobRow)
                .where(condition, *extra)
                .values(finished_at=now, updated_at=now, heartbeat_at=now, **values)
            )
            done = _rowcount(result) == 1
        if not done:
            logger.warning("job %s is no longer run by %s; outcome discarded", job_id, worker_id)
        return done

    def succeed(self, job_id: str, result: Mapping[str, Any], worker_id: str | None = None) -> bool:
        """Mark the job succeeded with a JSON ``result``; False if ``worker_id`` lost it."""
        values = {"status": "succeeded", "progress": 1.0, "message": "done", "result": dict(result)}
        return self._finish(job_id, worker_id, values)

    def fail(self, job_id: str, error: str, worker_id: str | None = None) -> bool:
        """Mark the job failed with ``error``; False if ``worker_id`` lost it (or it is done)."""
        text = error[:_MAX_ERROR] or "failed"
        return self._finish(
            job_id, worker_id, {"status": "failed", "message": text[:200], "error": text}
        )

    @staticmethod
    def cancel_in(session: Session, job_id: str, reason: str = "cancelled") -> bool:
        """Cancel the job in the caller's transaction if it is queued or running; whether it
        was."""
        now = utcnow()
        result = session.execute(
            sa.update(JobRow)
            .where(JobRow.id == job_id, JobRow.status.in_(("queued", "running")))
            .values(
                status="cancelled",
                message=reason[:200],
                finished_at=now,
                updated_at=now,
            )
            .execution_options(synchronize_session=False)
        )
        return _rowcount(result) == 1

    def cancel(self, job_id: str, reason: str = "cancelled") -> JobInfo:
        """Cancel a queued or running job (a finished one is returned as it is).

        A running job's worker finds at its next heartbeat or progress report that it no
        longer runs the job and stops, writing nothing. :class:`NotFoundError` for no job.
        """
        with self.db.session(write=True) as s:
            if s.get(JobRow, job_id) is None:
                raise NotFoundError(f"no job {job_id!r}", job_id=job_id)
            if self.cancel_in(s, job_id, reason):
                logger.info("job %s cancelled", job_id)
        return self.get(job_id)

    # -- recovery -------------------------------------------------------------------------

    def running(self, worker_prefix: str | None = None) -> tuple[JobInfo, ...]:
        """Running jobs (of workers whose id starts with ``worker_prefix``)."""
        query = sa.select(JobRow).where(JobRow.status == "running").order_by(JobRow.started_at)
        if worker_prefix is not None:
            query = query.where(JobRow.worker_id.startswith(worker_prefix, autoescape=True))
        with self.db.session() as s:
            return tuple(job_to_domain(r) for r in s.execute(query).scalars())

    def mark_lost(self, job: JobInfo, reason: str, *extra: sa.ColumnElement[bool]) -> bool:
        """Fail a running job whose worker is gone, unless it changed hands meanwhile."""
        if job.worker_id is None:
            return False
        text = f"worker lost: {reason}"
        values = {"status": "failed", "message": text[:200], "error": text}
        done = self._finish(job.id, job.worker_id, values, *extra)
        if done:
            logger.warning("job %s (%s) failed: %s", job.id, job.kind, text)
        return done

    def requeue_lost(self, job: JobInfo, reason: str, *extra: sa.ColumnElement[bool]) -> bool:
        """Queue a running job whose worker is gone again (to be claimed anew and resume),
        unless it changed hands meanwhile; whether it was."""
        if job.worker_id is None:
            return False
        now = utcnow()
        text = f"worker lost: {reason}; queued again"
        with self.db.session(write=True) as s:
            result = s.execute(
                sa.update(JobRow)
                .where(_running_by(job.id, job.worker_id), *extra)
                .values(status="queued", worker_id=None, message=text[:200], updated_at=now)
            )
            done = _rowcount(result) == 1
        if done:
            logger.warning("job %s (%s) queued again: %s", job.id, job.kind, text)
        return done

    def stale(self, stale_after_s: float) -> tuple[tuple[JobInfo, ...], datetime]:
        """Running jobs without a heartbeat for ``stale_after_s`` seconds, and the cutoff."""
        cutoff = utcnow() - timedelta(seconds=stale_after_s)
        query = sa.select(JobRow).where(JobRow.status == "running", JobRow.heartbeat_at < cutoff)
        with self.db.session() as s:
            return tuple(job_to_domain(r) for r in s.execute(query).scalars()), cutoff

    def recover(self, stale_after_s: float) -> tuple[JobInfo, ...]:
        """Fail running jobs without a heartbeat for ``stale_after_s`` seconds; the jobs failed.

        ``heartbeat_at`` is set when a job is claimed, so a job whose worker died before its
        first beat is recovered too.
        """
        cutoff = utcnow() - timedelta(seconds=stale_after_s)
        query = sa.select(JobRow).where(JobRow.status == "running", JobRow.heartbeat_at < cutoff)
        with self.db.session() as s:
            stale = [job_to_domain(r) for r in s.execute(query).scalars()]
        lost = []
        for job in stale:
            reason = f"no heartbeat for more than {stale_after_s:g} s from {job.worker_id}"
            # the beat must still be stale when the job is failed (a late beat saves it)
            if self.mark_lost(job, reason, JobRow.heartbeat_at < cutoff):
                lost.append(self.get(job.id))
        return tuple(lost)
