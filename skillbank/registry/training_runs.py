"""The runs of a training as its seeds finish: candidates, resumption, the choice of the best.

Each run (one seed, one job) ends by storing its candidate: the bundle of the skill it trained
(a ``candidate`` checkpoint) and its figures (its training record and its validation) as the
run's ``result``, in one transaction that first locks the training row (PostgreSQL: ``SELECT
... FOR UPDATE``; SQLite serialises writers), so that of runs finishing together exactly one
sees every run's candidate stored: that one chooses the best seed and registers it
(:func:`best_run`). A run resumed after its worker was lost drops the curve points past the
checkpoint it resumes from (:meth:`RunStore.resume_at`), so its curve reads as one run.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import sqlalchemy as sa

from skillbank.registry.db import Database
from skillbank.registry.models import utcnow
from skillbank.registry.training_models import TrainingRow, TrainingRunRow
from skillbank.registry.trainings import TrainingRunInfo, owned_run

__all__ = ["RunStore", "best_run", "selection_key"]

_LIVE = ("queued", "running")


def _number(value: Any, default: float) -> float:
    return (
        float(value) if isinstance(value, int | float) and not isinstance(value, bool) else default
    )


def selection_key(run: TrainingRunInfo) -> tuple[float, float, int]:
    """What the best seed has most of: the validation's success rate, then the training's
    own evaluated success, then the lowest seed (so that the choice is a function of the
    figures alone)."""
    result = run.result or {}
    validation = result.get("selection")
    rate = (
        _number(validation.get("success_rate"), -1.0) if isinstance(validation, Mapping) else -1.0
    )
    record = result.get("record")
    own = _number(record.get("eval_success_rate"), -1.0) if isinstance(record, Mapping) else -1.0
    return rate, own, -run.seed


def best_run(runs: Sequence[TrainingRunInfo]) -> TrainingRunInfo:
    """The run whose skill is registered: the greatest :func:`selection_key`."""
    return max(runs, key=selection_key)


class RunStore:
    """The finishing side of training runs over one :class:`Database`."""

    def __init__(self, db: Database) -> None:
        self.db = db

    def resume_at(self, run_id: str, worker_id: str, step: int) -> bool:
        """Run ``run_id`` resumes from its checkpoint at ``step``: its steps done and curve
        go back there and its attempt says so; False when ``worker_id`` lost its job."""
        with self.db.session(write=True) as s:
            run = owned_run(s, run_id, worker_id)
            if run is None:
                return False
            run.curve = [list(p) for p in run.curve or [] if int(p[0]) <= step]
            run.steps_done = int(step)
            history = [dict(h) for h in run.history or []]
            if history:
                history[-1]["resumed_from"] = int(step)
            run.history, run.updated_at = history, utcnow()
        return True

    def end_attempt(self, run_id: str, worker_id: str, how: str) -> None:
        """Say how the run's current attempt ended (when its worker is still its owner)."""
        with self.db.session(write=True) as s:
            run = owned_run(s, run_id, worker_id)
            if run is None or not run.history:
                return
            history = [dict(h) for h in run.history]
            history[-1]["ended"] = how
            run.history = history

    def note_lost(self, job_id: str, reason: str) -> None:
        """The worker of job ``job_id`` was lost (``reason``); its run's attempt says so."""
        with self.db.session(write=True) as s:
            run = s.execute(
                sa.select(TrainingRunRow).where(TrainingRunRow.job_id == job_id)
            ).scalar_one_or_none()
            if run is None or not run.history:
                return
            history = [dict(h) for h in run.history]
            history[-1].setdefault("ended", f"worker lost: {reason}"[:2000])
            run.history = history

    def attempts(self, job_id: str) -> int | None:
        """The attempts the run of job ``job_id`` has made; None for no such run."""
        with self.db.session() as s:
            found = s.execute(
                sa.select(TrainingRunRow.attempts).where(TrainingRunRow.job_id == job_id)
            ).scalar_one_or_none()
            return None if found is None else int(found)

    def store_candidate(
        self, training_id: str, run_id: str, worker_id: str, result: Mapping[str, Any]
    ) -> bool | None:
        """Store run ``run_id``'s figures (its candidate's blob is stored before); whether
        every run of the training now has its candidate (this caller then chooses), or None,
        storing nothing, when the training finished or ``worker_id`` lost the job."""
        with self.db.session(write=True) as s:
            lock = sa.select(TrainingRow.status).where(TrainingRow.id == training_id)
            if not self.db.is_sqlite:
                lock = lock.with_for_update()
            status = s.execute(lock).scalar_one_or_none()
            run = owned_run(s, run_id, worker_id)
            if status not in _LIVE or run is None:
                return None
            run.result, run.updated_at = dict(result), utcnow()
            s.flush()
            # read in Python: a JSON column may hold SQL NULL or JSON null for "none yet"
            results = s.execute(
                sa.select(TrainingRunRow.result).where(TrainingRunRow.training_id == training_id)
            ).scalars()
            return all(r is not None for r in results)
