"""Trainings and their runs as frozen values, read from their rows (and their jobs').

A training's status is its own once it finished (succeeded, failed, cancelled) and otherwise
follows its runs' jobs: a job failed by recovery (worker lost) fails its training even before
a handler was left to say so. A run's curve is bounded (:func:`append_curve`).
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.registry.jobs import JobInfo, job_to_domain
from skillbank.registry.models import JobRow, SkillRow, VersionRow
from skillbank.registry.queries import aware
from skillbank.registry.training_models import TrainingRow, TrainingRunRow

__all__ = [
    "MAX_CURVE_POINTS",
    "CurvePoint",
    "TrainingInfo",
    "TrainingRunInfo",
    "append_curve",
    "run_to_domain",
    "trainings_to_domain",
]

#: The most curve points a run keeps (see :func:`append_curve`).
MAX_CURVE_POINTS = 256
FINAL = ("succeeded", "failed", "cancelled")
_FINAL = FINAL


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


def run_to_domain(row: TrainingRunRow, job: JobRow) -> TrainingRunInfo:
    """A run's row and its job's as a frozen value."""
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
        runs[run.training_id].append(run_to_domain(run, job))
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
