"""The training store: requests to train a skill, their runs (one job per seed), progress, outcome.

A training is created with one run per seed, each run with its own ``training`` job, in one
transaction: a queued training always has its jobs. The worker of a run writes its progress
to the run (steps done, the latest evaluated success, the curve so far, at most
:data:`MAX_CURVE_POINTS` points: past them it is thinned to evenly spaced steps,
:func:`append_curve`) and registers
the skill it trained; the training is marked succeeded, with the new version, its alias and
the validation of the version queued, inside the registering transaction
(:meth:`TrainingStore.succeed_in`), so that a version made by a training is never stored
without its training saying so, nor the other way round.

Trainings are read as frozen values (:mod:`skillbank.registry.training_domain`): a training's
status is its own once it finished and otherwise follows its runs' jobs.

Cancelling (:meth:`TrainingStore.cancel`) marks the training cancelled and cancels its jobs
in one transaction, guarded by the training still being queued or running; the registering
transaction's own guarded update of the same row makes the two exclusive: either the version
is registered and the cancel is refused (409), or the training is cancelled and the
registration rolls back.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from typing import Any, cast

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import ConfigError, ConflictError, NotFoundError
from skillbank.registry.checkpoints import release_in
from skillbank.registry.db import Database
from skillbank.registry.jobs import JobStore
from skillbank.registry.models import AliasRow, JobRow, VersionRow, utcnow
from skillbank.registry.queries import newest_first
from skillbank.registry.training_domain import (
    FINAL,
    MAX_CURVE_POINTS,
    CurvePoint,
    TrainingInfo,
    TrainingRunInfo,
    append_curve,
    run_to_domain,
    trainings_to_domain,
)
from skillbank.registry.training_models import TRAINING_STATUSES, TrainingRow, TrainingRunRow
from skillbank.registry.validations import ValidationStore

__all__ = [
    "MAX_CURVE_POINTS",
    "TRAINING_JOB",
    "TRAINING_STATUSES",
    "CurvePoint",
    "TrainingInfo",
    "TrainingRunInfo",
    "TrainingStore",
    "append_curve",
    "trainings_to_domain",
]

TRAINING_JOB = "training"
_FINAL = FINAL
_LIVE = ("queued", "running")
_MAX_ERROR = 20_000


def _rowcount(result: sa.Result[Any]) -> int:
    return int(cast("sa.CursorResult[Any]", result).rowcount)


def owned_run(s: Session, run_id: str, worker_id: str) -> TrainingRunRow | None:
    """Run ``run_id``'s row in ``s`` while ``worker_id`` runs its job, else None (the job was
    cancelled, or recovered as lost): every write of a worker to its run goes through it."""
    found: TrainingRunRow | None = s.execute(
        sa.select(TrainingRunRow)
        .join(JobRow, JobRow.id == TrainingRunRow.job_id)
        .where(
            TrainingRunRow.id == run_id,
            JobRow.status == "running",
            JobRow.worker_id == worker_id,
        )
    ).scalar_one_or_none()
    return found


class TrainingStore:
    """Trainings over one :class:`Database`."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def _row(self, s: Session, training_id: str) -> TrainingRow:
        row = s.get(TrainingRow, training_id)
        if row is None:
            raise NotFoundError(f"no training {training_id!r}", training_id=training_id)
        return row

    # -- creation and reads ---------------------------------------------------------------

    def create(
        self,
        *,
        name: str,
        world_id: str,
        spec_text: str,
        algorithm: str,
        config: Mapping[str, Any],
        budget: int,
        seeds: Sequence[int],
        request: Mapping[str, Any],
        version_label: str = "",
        alias: str | None = None,
        from_composition_id: str | None = None,
        validate: Mapping[str, Any] | None = None,
        created_by: str | None = None,
    ) -> TrainingInfo:
        """Store a training with one run and one queued job per seed, in one transaction.

        ``validate`` (validation options) queues a validation of the version once it is
        registered; None queues none. The arguments are stored as given: they are checked
        before (:mod:`skillbank.api.submit_training`).
        """
        if not seeds:
            raise ConfigError("a training needs at least one seed", field="seeds")
        now = utcnow()
        training_id = str(uuid.uuid4())
        with self.db.session(write=True) as s:
            row = TrainingRow(
                id=training_id,
                name=name,
                version_label=version_label,
                alias=alias,
                world_id=world_id,
                spec_text=spec_text,
                algorithm=algorithm,
                config=dict(config),
                budget=budget,
                seeds=[int(x) for x in seeds],
                from_composition_id=from_composition_id,
                request=dict(request),
                status="queued",
                created_by=created_by,
                created_at=now,
                updated_at=now,
            )
            s.add(row)
            s.flush()
            for seed in seeds:
                run_id = str(uuid.uuid4())
                payload = {
                    "training_id": training_id,
                    "run_id": run_id,
                    "validate": None if validate is None else dict(validate),
                }
                job = JobStore.add(s, TRAINING_JOB, payload)
                s.add(
                    TrainingRunRow(
                        id=run_id,
                        training_id=training_id,
                        seed=int(seed),
                        job_id=job.id,
                        steps_done=0,
                        curve=[],
                        attempts=0,
                        created_at=now,
                        updated_at=now,
                    )
                )
            s.flush()
            return trainings_to_domain(s, [row])[0]

    def get(self, training_id: str) -> TrainingInfo:
        """A training by id; :class:`NotFoundError` otherwise."""
        with self.db.session() as s:
            return trainings_to_domain(s, [self._row(s, training_id)])[0]

    def list(self, *, offset: int = 0, limit: int = 50) -> tuple[tuple[TrainingInfo, ...], int]:
        """A page of trainings, newest first, and how many there are."""
        with self.db.session() as s:
            rows, count = newest_first(s, TrainingRow, offset, limit)
            return tuple(trainings_to_domain(s, rows)), count

    # -- the worker's side ----------------------------------------------------------------

    def start_run(
        self, training_id: str, run_id: str, worker_id: str, node_id: str | None = None
    ) -> TrainingRunInfo:
        """Run ``run_id`` is starting on ``worker_id`` (on node ``node_id``, default the
        worker): the training is running, the run's attempt counted and added to its history
        (the attempt before, if it never said how it ended, ended as its job's message says:
        its worker was lost); :class:`ConflictError` once the training has finished."""
        now = utcnow()
        with self.db.session(write=True) as s:
            row = self._row(s, training_id)
            if row.status in _FINAL:
                raise ConflictError(
                    f"training {training_id} has {row.status} already", status=row.status
                )
            run = s.get(TrainingRunRow, run_id)
            if run is None or run.training_id != training_id:
                raise NotFoundError(f"training {training_id} has no run {run_id!r}")
            job = s.get_one(JobRow, run.job_id)
            history = [dict(h) for h in run.history or []]
            if history and "ended" not in history[-1]:
                history[-1]["ended"] = history[-1].get("lost") or "worker lost"
            attempt = int(run.attempts) + 1
            history.append(
                {
                    "attempt": attempt,
                    "node_id": node_id or worker_id,
                    "worker_id": worker_id,
                    "started_at": now.isoformat(),
                }
            )
            row.status, row.updated_at = "running", now
            run.attempts, run.node_id, run.updated_at = attempt, node_id or worker_id, now
            run.history = history
            s.flush()
            return run_to_domain(run, job)

    def record_progress(
        self,
        run_id: str,
        worker_id: str,
        *,
        steps_done: int,
        points: Sequence[CurvePoint] = (),
        latest_success: float | None = None,
    ) -> bool:
        """Write a run's progress (curve ``points`` appended); False, writing nothing, when
        ``worker_id`` no longer runs its job (cancelled, or recovered as lost)."""
        with self.db.session(write=True) as s:
            run = owned_run(s, run_id, worker_id)
            if run is None:
                return False
            new = [[p.step, p.success, p.mean_return] for p in points]
            run.curve = append_curve(list(run.curve or []), new)
            run.steps_done = max(int(steps_done), 0)
            if latest_success is not None:
                run.latest_success = float(latest_success)
            run.updated_at = utcnow()
        return True

    def succeed_in(
        self,
        s: Session,
        version_id: int,
        *,
        training_id: str,
        run_id: str,
        worker_id: str,
        result: Mapping[str, Any],
        validate: Mapping[str, Any] | None = None,
        best_run_id: str | None = None,
    ) -> bool:
        """In the registering transaction ``s``: the training succeeded with ``version_id``
        (the skill of run ``best_run_id``, default ``run_id``), its alias set on it, its
        validation queued (``validate``: the options) and its checkpoints released.

        ``result`` is merged into the best run's stored result (``selected`` set). False,
        changing nothing, when the training is no longer queued or running (it was cancelled)
        or ``worker_id`` no longer runs run ``run_id``'s job: the caller must then roll the
        registration back. The guarded update locks the training row first, then the job is
        read, the order :meth:`cancel` takes them in.
        """
        now = utcnow()
        updated = s.execute(
            sa.update(TrainingRow)
            .where(TrainingRow.id == training_id, TrainingRow.status.in_(_LIVE))
            .values(status="succeeded", version_id=version_id, error=None, updated_at=now)
            .execution_options(synchronize_session=False)
        )
        if _rowcount(updated) != 1:
            return False
        run = s.get_one(TrainingRunRow, run_id)
        owner = s.execute(
            sa.select(JobRow.id).where(
                JobRow.id == run.job_id, JobRow.status == "running", JobRow.worker_id == worker_id
            )
        ).first()
        if owner is None:
            return False
        training = s.get_one(TrainingRow, training_id, populate_existing=True)
        if training.alias:
            self._point_alias(s, training.alias, version_id)
        best = run if best_run_id in (None, run_id) else s.get_one(TrainingRunRow, best_run_id)
        outcome = {**dict(best.result or {}), **dict(result), "selected": True}
        if validate is not None:
            validation = ValidationStore.add(
                s, options=validate, version_id=version_id, created_by=training.created_by
            )
            outcome["validation_id"] = validation.id
        best.result, best.updated_at = outcome, now
        release_in(s, training_id)
        s.flush()
        return True

    @staticmethod
    def _point_alias(s: Session, alias: str, version_id: int) -> None:
        skill_id = s.execute(
            sa.select(VersionRow.skill_id).where(VersionRow.id == version_id)
        ).scalar_one()
        existing = s.get(AliasRow, (skill_id, alias))
        if existing is None:
            s.add(
                AliasRow(skill_id=skill_id, alias=alias, version_id=version_id, updated_at=utcnow())
            )
        else:
            existing.version_id, existing.updated_at = version_id, utcnow()

    def fail(self, training_id: str, error: str) -> bool:
        """Mark a queued or running training failed with ``error``, and stop its other seeds
        (their jobs cancelled); whether it was."""
        with self.db.session(write=True) as s:
            result = s.execute(
                sa.update(TrainingRow)
                .where(TrainingRow.id == training_id, TrainingRow.status.in_(_LIVE))
                .values(status="failed", error=error[:_MAX_ERROR] or "failed", updated_at=utcnow())
                .execution_options(synchronize_session=False)
            )
            failed = _rowcount(result) == 1
            if failed:
                jobs = sa.select(TrainingRunRow.job_id).where(
                    TrainingRunRow.training_id == training_id
                )
                for job_id in s.execute(jobs).scalars().all():
                    JobStore.cancel_in(s, job_id, "cancelled: another seed of its training failed")
            return failed

    def mark_cancelled(self, training_id: str) -> bool:
        """Mark a queued or running training cancelled (its job was); whether it was."""
        with self.db.session(write=True) as s:
            result = s.execute(
                sa.update(TrainingRow)
                .where(TrainingRow.id == training_id, TrainingRow.status.in_(_LIVE))
                .values(status="cancelled", error="cancelled", updated_at=utcnow())
                .execution_options(synchronize_session=False)
            )
            return _rowcount(result) == 1

    # -- cancelling -----------------------------------------------------------------------

    def cancel(
        self, training_id: str, cancelled_by: str | None = None
    ) -> tuple[TrainingInfo, bool]:
        """Cancel a queued or running training and its jobs; ``(training, cancelled now)``.

        A training cancelled before is returned as it is (``False``); one that succeeded or
        failed is refused with :class:`ConflictError` (409). The worker of a running job stops
        at its next heartbeat or progress report, writing nothing.
        """
        reason = f"cancelled by {cancelled_by}" if cancelled_by else "cancelled"
        with self.db.session(write=True) as s:
            row = self._row(s, training_id)
            current = trainings_to_domain(s, [row])[0]
            if current.status == "cancelled":
                return current, False
            if current.status in _FINAL:
                raise self._finished(current)
            updated = s.execute(
                sa.update(TrainingRow)
                .where(TrainingRow.id == training_id, TrainingRow.status.in_(_LIVE))
                .values(status="cancelled", error=reason, updated_at=utcnow())
                .execution_options(synchronize_session=False)
            )
            cancelled = _rowcount(updated) == 1
            if cancelled:
                for run in current.runs:
                    JobStore.cancel_in(s, run.job.id, reason)
        after = self.get(training_id)
        if not cancelled:  # it finished meanwhile (its version was registered)
            raise self._finished(after)
        return after, True

    @staticmethod
    def _finished(training: TrainingInfo) -> ConflictError:
        what = (
            f"registered {training.skill}@{training.version}"
            if training.status == "succeeded"
            else training.error or training.status
        )
        return ConflictError(
            f"training {training.id} has {training.status} ({what}); only a queued or running "
            "training can be cancelled",
            training_id=training.id,
            status=training.status,
        )
