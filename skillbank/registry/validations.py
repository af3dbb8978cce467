"""The validation store: validations of compositions and skill versions, and their reports.

A validation and its job are written in one transaction. Its status is its job's; its report
(the :class:`skillbank.compose.validate.ValidationReport` as JSON) is stored when the job
succeeds.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import ConfigError, NotFoundError
from skillbank.registry.db import Database
from skillbank.registry.jobs import JobInfo, JobStore, job_to_domain
from skillbank.registry.models import CompositionRow, JobRow, SkillRow, VersionRow, utcnow
from skillbank.registry.queries import aware
from skillbank.registry.work_models import ValidationRow

VALIDATION_JOB = "validation"


@dataclass(frozen=True)
class ValidationInfo:
    """A validation of a composition (``composition_id``) or a skill version (``skill``,
    ``version``), with its job and, once run, its report."""

    id: str
    composition_id: str | None
    skill: str | None
    version: int | None
    version_id: int | None
    options: Mapping[str, Any]
    status: str
    report: Mapping[str, Any] | None
    passed: bool | None
    error: str | None
    job: JobInfo
    created_by: str | None
    created_at: datetime
    updated_at: datetime


def _to_domain(s: Session, row: ValidationRow) -> ValidationInfo:
    job_row = s.get(JobRow, row.job_id)
    if job_row is None:  # the foreign key forbids it; a clear error rather than a crash
        raise NotFoundError(f"validation {row.id} has no job {row.job_id}")
    job = job_to_domain(job_row)
    skill = number = None
    if row.version_id is not None:
        found = s.execute(
            sa.select(SkillRow.name, VersionRow.version)
            .join(VersionRow, VersionRow.skill_id == SkillRow.id)
            .where(VersionRow.id == row.version_id)
        ).one()
        skill, number = str(found[0]), int(found[1])
    return ValidationInfo(
        id=row.id,
        composition_id=row.composition_id,
        skill=skill,
        version=number,
        version_id=row.version_id,
        options=dict(row.options),
        status=job.status,
        report=None if row.report is None else dict(row.report),
        passed=row.passed,
        error=job.error,
        job=job,
        created_by=row.created_by,
        created_at=aware(row.created_at),
        updated_at=aware(row.updated_at),
    )


def _with_jobs(s: Session, rows: list[ValidationRow]) -> list[ValidationInfo]:
    """Validation rows as domain values, their jobs read in one query."""
    job_ids = [r.job_id for r in rows]
    if job_ids:  # _to_domain then finds them in the session
        list(s.execute(sa.select(JobRow).where(JobRow.id.in_(job_ids))).scalars())
    return [_to_domain(s, r) for r in rows]


def _newest_first(
    s: Session, condition: sa.ColumnElement[bool], offset: int, limit: int
) -> tuple[tuple[ValidationInfo, ...], int]:
    """A page of the validations meeting ``condition``, newest first (then by id: a stable
    order), and how many meet it."""
    count = s.execute(
        sa.select(sa.func.count()).select_from(ValidationRow).where(condition)
    ).scalar_one()
    rows = s.execute(
        sa.select(ValidationRow)
        .where(condition)
        .order_by(ValidationRow.created_at.desc(), ValidationRow.id)
        .offset(offset)
        .limit(limit)
    ).scalars()
    return tuple(_with_jobs(s, list(rows))), int(count)


class ValidationStore:
    """Validations over one :class:`Database`."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def create(
        self,
        *,
        options: Mapping[str, Any],
        composition_id: str | None = None,
        version_id: int | None = None,
        created_by: str | None = None,
    ) -> ValidationInfo:
        """Queue a validation of exactly one of a composition or a skill version."""
        with self.db.session(write=True) as s:
            row = self.add(
                s,
                options=options,
                composition_id=composition_id,
                version_id=version_id,
                created_by=created_by,
            )
            return _to_domain(s, row)

    @staticmethod
    def add(
        s: Session,
        *,
        options: Mapping[str, Any],
        composition_id: str | None = None,
        version_id: int | None = None,
        created_by: str | None = None,
    ) -> ValidationRow:
        """Insert a validation and its job in the caller's transaction."""
        if (composition_id is None) == (version_id is None):
            raise ConfigError("a validation needs exactly one of a composition or a skill version")
        if composition_id is not None and s.get(CompositionRow, composition_id) is None:
            raise NotFoundError(f"no composition {composition_id!r}")
        if version_id is not None and s.get(VersionRow, version_id) is None:
            raise NotFoundError(f"no skill version with id {version_id}")
        validation_id = str(uuid.uuid4())
        job = JobStore.add(s, VALIDATION_JOB, {"validation_id": validation_id})
        now = utcnow()
        row = ValidationRow(
            id=validation_id,
            job_id=job.id,
            composition_id=composition_id,
            version_id=version_id,
            options=dict(options),
            created_by=created_by,
            created_at=now,
            updated_at=now,
        )
        s.add(row)
        s.flush()
        return row

    def get(self, validation_id: str) -> ValidationInfo:
        """A validation by id; :class:`NotFoundError` otherwise."""
        with self.db.session() as s:
            row = s.get(ValidationRow, validation_id)
            if row is None:
                raise NotFoundError(f"no validation {validation_id!r}", validation_id=validation_id)
            return _to_domain(s, row)

    def of_composition(self, composition_id: str) -> tuple[ValidationInfo, ...]:
        """The validations of a composition, oldest first."""
        return self.of_compositions([composition_id])[composition_id]

    def of_compositions(
        self, composition_ids: Sequence[str]
    ) -> dict[str, tuple[ValidationInfo, ...]]:
        """The validations of each composition, oldest first, with two queries in all."""
        if not composition_ids:
            return {}
        found: dict[str, list[ValidationInfo]] = {c: [] for c in composition_ids}
        for v in self._where(ValidationRow.composition_id.in_(list(composition_ids))):
            found[str(v.composition_id)].append(v)
        return {c: tuple(v) for c, v in found.items()}

    def of_version(self, version_id: int) -> tuple[ValidationInfo, ...]:
        """The validations of a skill version, oldest first."""
        return tuple(self._where(ValidationRow.version_id == version_id))

    def _where(self, condition: sa.ColumnElement[bool]) -> list[ValidationInfo]:
        """The validations meeting ``condition``, oldest first; their jobs in one query."""
        with self.db.session() as s:
            rows = s.execute(
                sa.select(ValidationRow)
                .where(condition)
                .order_by(ValidationRow.created_at, ValidationRow.id)
            ).scalars()
            return _with_jobs(s, list(rows))

    def page_of_composition(
        self, composition_id: str, offset: int, limit: int
    ) -> tuple[tuple[ValidationInfo, ...], int]:
        """A page of a composition's validations, newest first, and how many it has;
        :class:`NotFoundError` when there is no such composition."""
        with self.db.session() as s:
            if s.get(CompositionRow, composition_id) is None:
                raise NotFoundError(
                    f"no composition {composition_id!r}", composition_id=composition_id
                )
            condition = ValidationRow.composition_id == composition_id
            return _newest_first(s, condition, offset, limit)

    def page_of_version(
        self, version_id: int, offset: int, limit: int
    ) -> tuple[tuple[ValidationInfo, ...], int]:
        """A page of a skill version's validations, newest first, and how many it has."""
        with self.db.session() as s:
            return _newest_first(s, ValidationRow.version_id == version_id, offset, limit)

    def record(self, validation_id: str, report: Mapping[str, Any], passed: bool | None) -> None:
        """Store the report of a finished validation."""
        with self.db.session(write=True) as s:
            row = s.get(ValidationRow, validation_id)
            if row is None:
                raise NotFoundError(f"no validation {validation_id!r}")
            row.report, row.passed, row.updated_at = dict(report), passed, utcnow()
