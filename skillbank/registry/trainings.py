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

A training's status is its own once it finished (succeeded, failed, cancelled) and otherwise
follows its runs' jobs: a job failed by recovery (worker lost) fails its training even before
a handler was left to say so.

Cancelling (:meth:`TrainingStore.cancel`) marks the training cancelled and cancels its jobs
in one transaction, guarded by the training still being queued or running; the registering
transaction's own guarded update of the same row makes the two exclusive: either the version
is registered and the cancel is refused (409), or the training is cancelled and the
registration rolls back.
"""

from __future__ import annotations

import bisect
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any, cast

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import ConfigError, ConflictError, NotFoundError
from skillbank.registry.checkpoints import release_in
from skillbank.registry.db import Database
from skillbank.registry.jobs import JobInfo, JobStore, job_to_domain
from skillbank.registry.models import AliasRow, JobRow, SkillRow, VersionRow, utcnow
from skillbank.registry.queries import aware, newest_first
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
]

TRAINING_JOB = "training"
#: The most curve points a run keeps (see :func:`append_curve`).
MAX_CURVE_POINTS = 256
_FINAL = ("succeeded", "failed", "cancelled")
_LIVE = ("queued", "running")
_MAX_ERROR = 20_000


@dataclass(frozen=True)
class CurvePoint:
    """The run at ``step``: its evaluated success and mean episode return, where known."""

    step: int
    success: float | None
    mean_return: float | None


@dataclass(frozen=True)
class TrainingRunInfo:
    """One seed of a training, run by ``job``; its status is its job's, ``succeeded`` as soon
    as its outcome (``result``) is stored."""

    id: str
    seed: int
    status: str
    steps_done: int
    latest_success: float | None
    curve: tuple[CurvePoint, ...]
    node_id: str | None
    attempts: int
    history: tuple[Mapping[str, Any], ...]
    result: Mapping[str, Any] | None
    job: JobInfo
    created_at: datetime
    updated_at: datetime


@dataclass(frozen=True)
class TrainingInfo:
    """A training as stored (frozen; never an ORM row).

    ``skill`` and ``version`` name the version it registered (``version_id``), ``validation_id``
    the validation queued for it; ``request`` is the request as it was written, ``config`` the
    trainer config as it runs (defaults filled in, the budget and first seed included).
    """

    id: str
    name: str
    version_label: str
    alias: str | None
    world_id: str
    spec: str
    algorithm: str
    config: Mapping[str, Any]
    budget: int
    seeds: tuple[int, ...]
    from_composition_id: str | None
    request: Mapping[str, Any]
    status: str
    error: str | None
    version_id: int | None
    skill: str | None
    version: int | None
    validation_id: str | None
    runs: tuple[TrainingRunInfo, ...]
    created_by: str | None
    created_at: datetime
    updated_at: datetime

    @property
    def done(self) -> bool:
        """Whether the training has finished (succeeded, failed or cancelled)."""
        return self.status in _FINAL

    @property
    def steps_done(self) -> int:
        """The steps its runs have done together."""
        return sum(r.steps_done for r in self.runs)


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def _curve(points: Sequence[Sequence[Any]]) -> tuple[CurvePoint, ...]:
    return tuple(
        CurvePoint(int(p[0]), _number(p[1]), _number(p[2]))
        for p in points
        if isinstance(p, list | tuple) and len(p) == 3 and _number(p[0]) is not None
    )


def append_curve(
    curve: Sequence[Sequence[Any]], points: Sequence[Sequence[Any]], limit: int = MAX_CURVE_POINTS
) -> list[list[Any]]:
    """``curve`` with ``points`` appended, at most ``limit`` points: once longer, it is thinned
    to half the bound, the points nearest to evenly spaced steps from its first to its newest
    (both kept), so the whole run stays drawn at an even resolution."""
    out = [list(p) for p in (*curve, *points)]
    if len(out) <= max(limit, 2):
        return out
    keep = max(limit // 2, 2)
    steps = [float(p[0]) for p in out]
    first, last = steps[0], steps[-1]
    chosen = []
    for i in range(keep):
        target = first + (last - first) * i / (keep - 1)
        j = min(bisect.bisect_left(steps, target), len(out) - 1)
        if j > 0 and target - steps[j - 1] <= steps[j] - target:
            j -= 1
        chosen.append(j)
    return [out[j] for j in sorted(set(chosen))]


def _run_to_domain(row: TrainingRunRow, job: JobRow) -> TrainingRunInfo:
    return TrainingRunInfo(
        id=row.id,
        seed=int(row.seed),
        # its outcome commits with the version it registered, before its job is marked done
        status="succeeded" if row.result is not None and job.status == "running" else job.status,
        steps_done=int(row.steps_done),
        latest_success=row.latest_success,
        curve=_curve(row.curve or []),
        node_id=row.node_id,
        attempts=int(row.attempts),
        history=tuple(dict(h) for h in row.history or []),
        result=None if row.result is None else dict(row.result),
        job=job_to_domain(job),
        created_at=aware(row.created_at),
        updated_at=aware(row.updated_at),
    )


def _effective(row: TrainingRow, runs: Sequence[TrainingRunInfo]) -> tuple[str, str | None]:
    """The training's status and error: its own once final, else its runs' jobs'."""
    if row.status in _FINAL:
        return row.status, row.error
    jobs = [r.job for r in runs]
    failed = [j for j in jobs if j.status == "failed"]
    if failed:
        return "failed", failed[0].error
    if any(j.status == "cancelled" for j in jobs):
        return "cancelled", "cancelled"
    if row.status == "running" or any(j.status == "running" for j in jobs):
        return "running", None
    return row.status, None


def trainings_to_domain(s: Session, rows: Sequence[TrainingRow]) -> list[TrainingInfo]:
    """Training rows with their runs, jobs and versions, as frozen values (three queries)."""
    ids = [r.id for r in rows]
    if not ids:
        return []
    runs: dict[str, list[TrainingRunInfo]] = {i: [] for i in ids}
    for run, job in s.execute(
        sa.select(TrainingRunRow, JobRow)
        .join(JobRow, JobRow.id == TrainingRunRow.job_id)
        .where(TrainingRunRow.training_id.in_(ids))
        .order_by(TrainingRunRow.training_id, TrainingRunRow.seed)
    ).all():
        runs[run.training_id].append(_run_to_domain(run, job))
    version_ids = [r.version_id for r in rows if r.version_id is not None]
    versions: dict[int, tuple[str, int]] = {}
    if version_ids:
        for vid, name, number in s.execute(
            sa.select(VersionRow.id, SkillRow.name, VersionRow.version)
            .join(SkillRow, SkillRow.id == VersionRow.skill_id)
            .where(VersionRow.id.in_(version_ids))
        ).all():
            versions[int(vid)] = (str(name), int(number))
    out = []
    for row in rows:
        mine = tuple(runs[row.id])
        status, error = _effective(row, mine)
        named = versions.get(row.version_id) if row.version_id is not None else None
        validation = next(
            (
                str(r.result["validation_id"])
                for r in mine
                if r.result and "validation_id" in r.result
            ),
            None,
        )
        out.append(
            TrainingInfo(
                id=row.id,
                name=row.name,
                version_label=row.version_label,
                alias=row.alias,
                world_id=row.world_id,
                spec=row.spec_text,
                algorithm=row.algorithm,
                config=dict(row.config),
                budget=int(row.budget),
                seeds=tuple(int(x) for x in row.seeds),
                from_composition_id=row.from_composition_id,
                request=dict(row.request),
                status=status,
                error=error,
                version_id=row.version_id,
                skill=None if named is None else named[0],
                version=None if named is None else named[1],
                validation_id=validation,
                runs=mine,
                created_by=row.created_by,
                created_at=aware(row.created_at),
                updated_at=aware(row.updated_at),
            )
        )
    return out


def _rowcount(result: sa.Result[Any]) -> int:
    return int(cast("sa.CursorResult[Any]", result).rowcount)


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
            return _run_to_domain(run, job)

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
            run = s.execute(
                sa.select(TrainingRunRow)
                .join(JobRow, JobRow.id == TrainingRunRow.job_id)
                .where(
                    TrainingRunRow.id == run_id,
                    JobRow.status == "running",
                    JobRow.worker_id == worker_id,
                )
            ).scalar_one_or_none()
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
