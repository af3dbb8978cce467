"""Running one claimed job, and recovering the jobs of workers that are gone.

:func:`run_job` never lets a job get lost: whatever the handler raises fails the job with the
error's message (and calls the handler's ``on_failure``); an interrupt of the worker itself
fails it as well before the interrupt goes on. The handler runs within the job's work budget
(:func:`job_budget`): beyond its limits or its deadline the job fails, with that reason.
A cancelled job is lost to its worker like a recovered one: its outcome is never written.
While the handler runs, a heartbeat thread beats every ``heartbeat_s`` seconds, so a long
computation that reports no progress is not taken for a dead one; when a beat finds the job
taken away (recovered meanwhile), the handler's next progress report raises
:class:`JobAborted`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Mapping
from contextlib import AbstractContextManager

import sqlalchemy as sa

from skillbank.budget import WorkBudget, within
from skillbank.errors import SkillbankError
from skillbank.registry import Registry
from skillbank.registry.jobs import JobInfo, JobStore
from skillbank.registry.models import JobRow
from skillbank.workers.handlers import Handler, Handlers, JobAborted, JobContext, json_safe
from skillbank.workers.identity import ProcessIdentity

logger = logging.getLogger(__name__)

DEFAULT_HEARTBEAT_S = 5.0
DEFAULT_STALE_AFTER_S = 60.0


def describe_error(exc: BaseException) -> str:
    """The text a failed job shows: the domain message, or the type and message otherwise."""
    if isinstance(exc, SkillbankError):
        return f"{type(exc).__name__}: {exc.message}"
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def job_budget(
    registry: Registry, job: JobInfo, handler: Handler | None = None
) -> AbstractContextManager[WorkBudget]:
    """The work bounds of one job: the registry's limits, with the deadline the handler's
    ``seconds`` limit names (``job_seconds`` by default) from now."""
    limits = registry.limits
    field = "job_seconds" if handler is None else handler.seconds
    seconds: float | None = getattr(limits, field)
    return within(limits, seconds, f"job {job.id} ({job.kind})", f"SKILLBANK_{field.upper()}")


def _beat(ctx: JobContext, stop: threading.Event, every_s: float) -> None:
    while not stop.wait(every_s):
        try:
            if not ctx.beat():
                ctx.lost.set()
                return
        except SkillbankError as exc:  # a database hiccup: try again at the next beat
            logger.warning("heartbeat of job %s failed: %s", ctx.job.id, exc)


def record_failure(registry: Registry, handler: Handler | None, job: JobInfo, error: str) -> None:
    """Call the handler's ``on_failure`` (a failure there is logged, never raised)."""
    if handler is None or handler.on_failure is None:
        return
    try:
        handler.on_failure(registry, job, error)
    except Exception:  # the job is failed already; the subject's status follows the job's
        logger.exception("on_failure of job %s (%s) raised", job.id, job.kind)


def run_job(
    registry: Registry,
    job: JobInfo,
    worker_id: str,
    handlers: Handlers,
    heartbeat_s: float = DEFAULT_HEARTBEAT_S,
) -> JobInfo:
    """Run a job claimed by ``worker_id`` to its end; the job as stored afterwards."""
    store = JobStore(registry.db)
    handler = handlers.get(job.kind)
    if handler is None:
        known = ", ".join(sorted(handlers)) or "none"
        store.fail(job.id, f"no handler for job kind {job.kind!r} (known: {known})", worker_id)
        return store.get(job.id)
    ctx = JobContext(registry, job, worker_id)
    stop = threading.Event()
    beater = threading.Thread(
        target=_beat, args=(ctx, stop, heartbeat_s), name=f"beat-{job.id[:8]}", daemon=True
    )
    beater.start()
    try:
        with job_budget(registry, job, handler):
            result = handler.run(ctx)
        ctx.check()
    except JobAborted as exc:
        logger.warning("%s", exc)
    except Exception as exc:
        error = describe_error(exc)
        logger.info("job %s (%s) failed: %s", job.id, job.kind, error, exc_info=exc)
        if store.fail(job.id, error, worker_id):
            record_failure(registry, handler, job, error)
    except BaseException as exc:  # interrupted: the job must not stay "running" forever
        error = f"worker interrupted ({type(exc).__name__})"
        if store.fail(job.id, error, worker_id):
            record_failure(registry, handler, job, error)
        raise
    else:
        store.succeed(job.id, json_safe(dict(result)), worker_id)
    finally:
        stop.set()
        beater.join(timeout=heartbeat_s + 1.0)
    return store.get(job.id)


def lose_job(
    registry: Registry,
    handlers: Mapping[str, Handler],
    job: JobInfo,
    reason: str,
    *extra: sa.ColumnElement[bool],
) -> JobInfo | None:
    """A running job whose worker is gone: queued again when its handler's ``resume`` says so
    (a training with attempts left resumes from its checkpoint), else failed as lost with its
    ``on_failure`` called; the job afterwards, or None when it changed hands meanwhile."""
    store = JobStore(registry.db)
    handler = handlers.get(job.kind)
    resume = False
    if handler is not None and handler.resume is not None:
        try:
            resume = handler.resume(registry, job, reason)
        except Exception:  # deciding failed: the old rule, the job fails
            logger.exception("resume of job %s (%s) raised", job.id, job.kind)
    if resume and store.requeue_lost(job, reason, *extra):
        return store.get(job.id)
    if store.mark_lost(job, reason, *extra):
        after = store.get(job.id)
        record_failure(registry, handler, after, after.error or "worker lost")
        return after
    return None


def recover_jobs(
    registry: Registry,
    handlers: Mapping[str, Handler],
    identity: ProcessIdentity,
    stale_after_s: float = DEFAULT_STALE_AFTER_S,
) -> tuple[JobInfo, ...]:
    """Fail, or queue again to resume (:func:`lose_job`), the running jobs of workers that
    are gone; those jobs as they are afterwards.

    Workers on this host whose process is gone (or an earlier incarnation of this process)
    are recognised at once; any other worker once its heartbeat is ``stale_after_s`` old.
    """
    store = JobStore(registry.db)
    lost: list[JobInfo] = []
    for job in store.running():
        reason = identity.lost_reason(job.worker_id)
        if reason is not None and (after := lose_job(registry, handlers, job, reason)):
            lost.append(after)
    stale, cutoff = store.stale(stale_after_s)
    for job in stale:
        reason = f"no heartbeat for more than {stale_after_s:g} s from {job.worker_id}"
        # the beat must still be stale when the job is failed (a late beat saves it)
        after = lose_job(registry, handlers, job, reason, JobRow.heartbeat_at < cutoff)
        if after is not None:
            lost.append(after)
    return tuple(lost)
