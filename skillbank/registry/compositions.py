"""The composition store: compositions of pinned skill versions, their jobs, policies, results.

A composition is identified by its *canonical key* (a digest of the query over pinned
versions, the method and the options, see :func:`canonical_key`): asking for the same one
again returns the stored composition instead of computing it twice. Creating a composition
writes the composition, its operands, its first job and the link between them in one
transaction, so a queued composition always has a job and a job never lacks its composition.

A composition's status is its own once it succeeded (its policy is stored), and otherwise
that of its newest job: a job failed by recovery (worker lost) fails its composition even
when no handler was left to say so.

The composed policy is a blob referenced from ``composition_artifacts`` (``RESTRICT`` on the
blob), so it cannot be deleted while its composition exists.
"""

from __future__ import annotations

import hashlib
import json
import logging
import uuid
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import ConflictError, JobError, NotFoundError
from skillbank.registry.blobs import insert_ignore
from skillbank.registry.jobs import JobInfo, JobStore, job_to_domain
from skillbank.registry.models import (
    CompositionOperandRow,
    CompositionRow,
    JobRow,
    SkillRow,
    VersionRow,
    utcnow,
)
from skillbank.registry.queries import aware
from skillbank.registry.store import Registry
from skillbank.registry.work_models import CompositionArtifactRow, CompositionJobRow

logger = logging.getLogger(__name__)

COMPOSITION_JOB = "composition"
POLICY_ROLE = "policy"
POLICY_FILE = "policy.zip"


@dataclass(frozen=True)
class OperandInfo:
    """Component ``position`` of a composition is version ``version`` of ``skill``."""

    position: int
    skill: str
    version: int
    version_id: int


@dataclass(frozen=True)
class PolicyInfo:
    """The stored composed-policy zip."""

    sha256: str
    size: int
    filename: str


@dataclass(frozen=True)
class CompositionInfo:
    """A composition as stored (frozen; never an ORM row)."""

    id: str
    formula: str
    canonical_key: str
    method: str
    options: Mapping[str, Any]
    status: str
    operands: tuple[OperandInfo, ...]
    product: Mapping[str, Any] | None
    record: Mapping[str, Any] | None
    error: str | None
    policy: PolicyInfo | None
    job: JobInfo | None
    created_by: str | None
    created_at: datetime
    updated_at: datetime
    #: asked for by specification: spec, world, chosen query, skills and equivalence proof
    by_spec: Mapping[str, Any] | None = None


def canonical_key(pinned_formula: str, method: str, options: Mapping[str, Any]) -> str:
    """``sha256(json({query, method, options}))``: equal for the same composition.

    ``pinned_formula`` is the normalised query text over pinned versions (``a@3 & b@1``).
    """
    text = json.dumps(
        {"query": pinned_formula, "method": method, "options": dict(options)},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _effective(row: CompositionRow, job: JobInfo | None) -> tuple[str, str | None]:
    if row.status == "succeeded" or job is None:
        return row.status, row.error
    return job.status, job.error if job.status == "failed" else None


def composition_to_domain(s: Session, row: CompositionRow) -> CompositionInfo:
    """A composition row with its operands, newest job and policy, as a frozen value."""
    return compositions_to_domain(s, [row])[0]


def compositions_to_domain(s: Session, rows: Sequence[CompositionRow]) -> list[CompositionInfo]:
    """:func:`composition_to_domain` of many rows with three queries in all, not per row."""
    ids = [r.id for r in rows]
    if not ids:
        return []
    jobs: dict[str, JobRow] = {}
    job_rows = s.execute(
        sa.select(CompositionJobRow.composition_id, JobRow)
        .join(JobRow, CompositionJobRow.job_id == JobRow.id)
        .where(CompositionJobRow.composition_id.in_(ids))
        .order_by(JobRow.created_at.desc(), JobRow.id.desc())
    ).all()
    for composition_id, newest in job_rows:
        jobs.setdefault(str(composition_id), newest)  # the first is the newest
    operands: dict[str, list[OperandInfo]] = {i: [] for i in ids}
    operand_rows = s.execute(
        sa.select(
            CompositionOperandRow.composition_id,
            CompositionOperandRow.position,
            SkillRow.name,
            VersionRow.version,
            VersionRow.id,
        )
        .join(VersionRow, VersionRow.id == CompositionOperandRow.version_id)
        .join(SkillRow, SkillRow.id == VersionRow.skill_id)
        .where(CompositionOperandRow.composition_id.in_(ids))
        .order_by(CompositionOperandRow.composition_id, CompositionOperandRow.position)
    ).all()
    for c, p, n, v, i in operand_rows:
        operands[str(c)].append(OperandInfo(int(p), str(n), int(v), int(i)))
    artifacts = {
        a.composition_id: a
        for a in s.execute(
            sa.select(CompositionArtifactRow).where(
                CompositionArtifactRow.composition_id.in_(ids),
                CompositionArtifactRow.role == POLICY_ROLE,
            )
        ).scalars()
    }
    out = []
    for row in rows:
        job_row = jobs.get(row.id)
        job = None if job_row is None else job_to_domain(job_row)
        status, error = _effective(row, job)
        artifact = artifacts.get(row.id)
        policy = (
            None
            if artifact is None
            else PolicyInfo(artifact.blob_sha256, int(artifact.size), artifact.filename)
        )
        out.append(
            CompositionInfo(
                id=row.id,
                formula=row.formula,
                canonical_key=row.canonical_key,
                method=row.method,
                options=dict(row.options),
                status=status,
                operands=tuple(operands[row.id]),
                product=None if row.product_fspa is None else dict(row.product_fspa),
                record=None if row.results is None else dict(row.results),
                error=error,
                policy=policy,
                job=job,
                created_by=row.created_by,
                created_at=aware(row.created_at),
                updated_at=aware(row.updated_at),
                by_spec=None if row.by_spec is None else dict(row.by_spec),
            )
        )
    return out


class CompositionStore:
    """Compositions over a :class:`Registry` (its database and blob store)."""

    def __init__(self, registry: Registry) -> None:
        self.registry = registry
        self.db = registry.db
        self.jobs = JobStore(registry.db)

    def _row(self, s: Session, composition_id: str) -> CompositionRow:
        row = s.get(CompositionRow, composition_id)
        if row is None:
            raise NotFoundError(f"no composition {composition_id!r}", composition_id=composition_id)
        return row

    def _check_usable(self, s: Session, version_ids: Sequence[int]) -> None:
        query = sa.select(VersionRow, SkillRow.name).join(
            SkillRow, SkillRow.id == VersionRow.skill_id
        )
        query = query.where(VersionRow.id.in_(list(version_ids)))
        if not self.db.is_sqlite:
            # lock the versions so that none is archived while this composition is created
            query = query.with_for_update(of=VersionRow)
        rows = s.execute(query).all()
        found = {r.id for r, _ in rows}
        missing = sorted(set(version_ids) - found)
        if missing:
            raise NotFoundError(f"no skill version with id(s) {missing}")
        archived = sorted(f"{name}@{r.version}" for r, name in rows if r.archived)
        if archived:
            raise ConflictError(
                f"archived version(s) cannot be composed: {', '.join(archived)}; "
                "pin a live version or use `latest`",
                archived=archived,
            )

    def create_or_get(
        self,
        *,
        formula: str,
        method: str,
        options: Mapping[str, Any],
        version_ids: Sequence[int],
        payload: Mapping[str, Any] | None = None,
        created_by: str | None = None,
        by_spec: Mapping[str, Any] | None = None,
    ) -> tuple[CompositionInfo, bool]:
        """The composition of ``version_ids`` (component order) under the pinned ``formula``.

        Returns ``(composition, queued)``: ``queued`` is True when a job was queued for it
        (a new composition, or the retry of a failed one), False when an existing
        composition (queued, running or succeeded) is returned as is. Archived versions are
        refused with :class:`ConflictError`. ``by_spec`` records the specification the
        composition was asked for (kept on an existing composition that has none).
        """
        key = canonical_key(formula, method, options)
        now = utcnow()
        with self.db.session(write=True) as s:
            self._check_usable(s, version_ids)
            new_id = str(uuid.uuid4())
            values: dict[str, object] = {
                "id": new_id,
                "formula": formula,
                "canonical_key": key,
                "method": method,
                "options": dict(options),
                "status": "queued",
                "created_by": created_by,
                "created_at": now,
                "updated_at": now,
                "by_spec": None if by_spec is None else dict(by_spec),
            }
            inserted = insert_ignore(s, CompositionRow, values)
            existing = sa.select(CompositionRow).where(CompositionRow.canonical_key == key)
            if not self.db.is_sqlite:
                # two requests retrying the same failed composition queue one job, not two
                existing = existing.with_for_update()
            row = s.execute(existing).scalar_one()
            if inserted:
                s.add_all(
                    CompositionOperandRow(composition_id=row.id, position=i, version_id=v)
                    for i, v in enumerate(version_ids)
                )
            else:
                if by_spec is not None and row.by_spec is None:
                    row.by_spec = dict(by_spec)
                    s.flush()
                current = composition_to_domain(s, row)
                if current.status != "failed":
                    return current, False
                row.status, row.error, row.updated_at = "queued", None, now
            self._queue(s, row.id, payload or {})
            s.flush()
            return composition_to_domain(s, row), True

    def _queue(self, s: Session, composition_id: str, payload: Mapping[str, Any]) -> JobRow:
        job = JobStore.add(s, COMPOSITION_JOB, {**payload, "composition_id": composition_id})
        s.add(CompositionJobRow(job_id=job.id, composition_id=composition_id, created_at=utcnow()))
        return job

    def get(self, composition_id: str) -> CompositionInfo:
        """A composition by id; :class:`NotFoundError` otherwise."""
        with self.db.session() as s:
            return composition_to_domain(s, self._row(s, composition_id))

    def list(self, *, offset: int = 0, limit: int = 50) -> tuple[tuple[CompositionInfo, ...], int]:
        """Compositions, newest first, and their total count."""
        with self.db.session() as s:
            count = s.execute(sa.select(sa.func.count()).select_from(CompositionRow)).scalar_one()
            rows = s.execute(
                sa.select(CompositionRow)
                .order_by(CompositionRow.created_at.desc(), CompositionRow.id)
                .offset(offset)
                .limit(limit)
            ).scalars()
            return tuple(compositions_to_domain(s, list(rows))), int(count)

    # -- the worker's side ----------------------------------------------------------------

    def set_status(self, composition_id: str, status: str, error: str | None = None) -> None:
        """Record ``running`` or ``failed`` (with the reason) on the composition row."""
        with self.db.session(write=True) as s:
            row = self._row(s, composition_id)
            if row.status == "succeeded":
                return  # a succeeded composition keeps its policy and status
            row.status, row.error, row.updated_at = status, error, utcnow()

    def record_success(
        self,
        composition_id: str,
        *,
        product: Mapping[str, Any],
        record: Mapping[str, Any],
        policy_zip: bytes,
    ) -> PolicyInfo:
        """Store the policy zip as a blob and the results; the composition has succeeded."""
        sha = hashlib.sha256(policy_zip).hexdigest()
        size = len(policy_zip)
        # the blob is written (and touched) first, in its own transaction, as registration does
        self.registry.blobs.put(sha, size, zlib.crc32(policy_zip), [policy_zip])
        now = utcnow()
        with self.db.session(write=True) as s:
            row = self._row(s, composition_id)
            existing = s.get(CompositionArtifactRow, (composition_id, POLICY_ROLE))
            if existing is None:
                s.add(
                    CompositionArtifactRow(
                        composition_id=composition_id,
                        role=POLICY_ROLE,
                        filename=POLICY_FILE,
                        blob_sha256=sha,
                        size=size,
                        created_at=now,
                    )
                )
            else:
                existing.blob_sha256, existing.size, existing.created_at = sha, size, now
            row.product_fspa, row.results = dict(product), dict(record)
            row.status, row.error, row.updated_at = "succeeded", None, now
        return PolicyInfo(sha, size, POLICY_FILE)

    def policy(self, composition_id: str) -> PolicyInfo:
        """The stored policy; :class:`JobError` (409) while the composition is not ready."""
        info = self.get(composition_id)
        if info.policy is None:
            reason = f": {info.error}" if info.error else ""
            raise JobError(
                f"composition {composition_id} has no policy yet (status {info.status}{reason})",
                status=info.status,
                composition_id=composition_id,
            )
        return info.policy

    def policy_bytes(self, composition_id: str) -> bytes:
        """The policy zip, read from its blob and checked against its sha256."""
        return self.registry.blobs.read(self.policy(composition_id).sha256)
