"""Checkpoints of training runs: blobs referenced by ``training_checkpoints`` rows.

A run keeps at most one row of each kind: ``state`` (its trainer's latest state, replaced at
each save) and ``candidate`` (the bundle of the skill it trained, kept until the training
chose its best seed). The blob is stored first, then the row written, guarded by the worker
still running the run's job: a worker that lost its job (cancelled, or recovered as lost)
writes no row, and the blob it left is unreferenced, for `db gc` to collect. `db gc` keeps a
blob while a row refers to it and first releases (deletes) the rows of finished trainings
(:meth:`CheckpointStore.release_finished`); a training that registers its version releases its
own in the registering transaction.
"""

from __future__ import annotations

import hashlib
import logging
import uuid
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, cast

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.registry.blobs import BlobStore
from skillbank.registry.models import JobRow, utcnow
from skillbank.registry.training_models import (
    CHECKPOINT_KINDS,
    TrainingCheckpointRow,
    TrainingRow,
    TrainingRunRow,
)

__all__ = ["Checkpoint", "CheckpointStore"]

logger = logging.getLogger(__name__)
_FINAL = ("succeeded", "failed", "cancelled")


@dataclass(frozen=True)
class Checkpoint:
    """A stored checkpoint: its run, kind, step, the attempt that wrote it and its blob."""

    run_id: str
    kind: str
    step: int
    attempt: int
    sha256: str
    size: int


def _pieces(data: bytes, size: int) -> Iterator[bytes]:
    for start in range(0, len(data), size):
        yield data[start : start + size]


def _owner(job_id: str, worker_id: str) -> sa.Select[Any]:
    return sa.select(JobRow.id).where(
        JobRow.id == job_id, JobRow.status == "running", JobRow.worker_id == worker_id
    )


def release_in(s: Session, training_id: str) -> int:
    """Delete the checkpoint rows of ``training_id``'s runs in transaction ``s``; how many."""
    runs = sa.select(TrainingRunRow.id).where(TrainingRunRow.training_id == training_id)
    result = s.execute(
        sa.delete(TrainingCheckpointRow)
        .where(TrainingCheckpointRow.run_id.in_(runs))
        .execution_options(synchronize_session=False)
    )
    return int(cast("sa.CursorResult[Any]", result).rowcount)


class CheckpointStore:
    """Checkpoints over one :class:`BlobStore` (and its database)."""

    def __init__(self, blobs: BlobStore) -> None:
        self.blobs = blobs
        self.db = blobs.db

    def save(
        self,
        run_id: str,
        kind: str,
        data: bytes,
        *,
        step: int,
        attempt: int,
        job_id: str,
        worker_id: str,
    ) -> Checkpoint | None:
        """Store ``data`` as the run's ``kind`` checkpoint; None, writing no row, when
        ``worker_id`` no longer runs job ``job_id``."""
        if kind not in CHECKPOINT_KINDS:
            raise ValueError(f"unknown checkpoint kind {kind!r}")
        if not self._owns(job_id, worker_id):
            return None
        sha = hashlib.sha256(data).hexdigest()
        pieces = _pieces(data, self.blobs.chunk_size) if data else iter([b""])
        self.blobs.put(sha, len(data), zlib.crc32(data), pieces)
        with self.db.session(write=True) as s:
            written = self._write(s, run_id, kind, step, attempt, sha, len(data), job_id, worker_id)
        if not written:  # lost meanwhile: the blob is nobody's (unless another put shares it)
            self.blobs.discard_new([sha])
            return None
        logger.info("run %s: %s checkpoint at step %d (%d bytes)", run_id, kind, step, len(data))
        return Checkpoint(run_id, kind, step, attempt, sha, len(data))

    def _owns(self, job_id: str, worker_id: str) -> bool:
        with self.db.session() as s:
            return s.execute(_owner(job_id, worker_id)).first() is not None

    @staticmethod
    def _write(
        s: Session,
        run_id: str,
        kind: str,
        step: int,
        attempt: int,
        sha: str,
        size: int,
        job_id: str,
        worker_id: str,
    ) -> bool:
        if s.execute(_owner(job_id, worker_id)).first() is None:
            return False
        row = s.execute(
            sa.select(TrainingCheckpointRow).where(
                TrainingCheckpointRow.run_id == run_id, TrainingCheckpointRow.kind == kind
            )
        ).scalar_one_or_none()
        if row is None:
            row = TrainingCheckpointRow(id=str(uuid.uuid4()), run_id=run_id, kind=kind)
            s.add(row)
        row.step, row.attempt, row.blob_sha256, row.size = step, attempt, sha, size
        row.created_at = utcnow()
        return True

    def latest(self, run_id: str, kind: str) -> Checkpoint | None:
        """The run's ``kind`` checkpoint, or None."""
        with self.db.session() as s:
            row = s.execute(
                sa.select(TrainingCheckpointRow).where(
                    TrainingCheckpointRow.run_id == run_id, TrainingCheckpointRow.kind == kind
                )
            ).scalar_one_or_none()
            if row is None:
                return None
            return Checkpoint(
                row.run_id, row.kind, int(row.step), int(row.attempt), row.blob_sha256, row.size
            )

    def read(self, checkpoint: Checkpoint) -> bytes:
        """A checkpoint's bytes, checked against its sha256."""
        return self.blobs.read(checkpoint.sha256)

    def of_training(self, training_id: str) -> tuple[Checkpoint, ...]:
        """The checkpoints of a training's runs, by run and kind."""
        with self.db.session() as s:
            rows = s.execute(
                sa.select(TrainingCheckpointRow)
                .join(TrainingRunRow, TrainingRunRow.id == TrainingCheckpointRow.run_id)
                .where(TrainingRunRow.training_id == training_id)
                .order_by(TrainingCheckpointRow.run_id, TrainingCheckpointRow.kind)
            ).scalars()
            return tuple(
                Checkpoint(r.run_id, r.kind, int(r.step), int(r.attempt), r.blob_sha256, r.size)
                for r in rows
            )

    def release_finished(self) -> int:
        """Delete the checkpoint rows of finished trainings (their blobs become collectable);
        how many."""
        finished = (
            sa.select(TrainingRunRow.id)
            .join(TrainingRow, TrainingRow.id == TrainingRunRow.training_id)
            .where(TrainingRow.status.in_(_FINAL))
        )
        with self.db.session(write=True) as s:
            result = s.execute(
                sa.delete(TrainingCheckpointRow)
                .where(TrainingCheckpointRow.run_id.in_(finished))
                .execution_options(synchronize_session=False)
            )
            count = int(cast("sa.CursorResult[Any]", result).rowcount)
        if count:
            logger.info("released %d checkpoint(s) of finished trainings", count)
        return count
