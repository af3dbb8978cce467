"""The training job's checkpoints: the trainer's state saved to and resumed from the registry.

:class:`StoredCheckpoints` is the :class:`~skillbank.skills.checkpoint.Checkpointer` a training
run trains with: it saves the trainer's state as the run's ``state`` checkpoint (a blob and a
row, :class:`~skillbank.registry.checkpoints.CheckpointStore`), guarded by the worker still
owning the job (a lost worker stops at its next save, writing no row), and gives the trainer
the run's latest state when an attempt resumes, the run's curve cut back to that step.
"""

from __future__ import annotations

import logging

from skillbank.registry.checkpoints import CheckpointStore
from skillbank.registry.training_runs import RunStore
from skillbank.registry.trainings import TrainingRunInfo
from skillbank.skills.checkpoint import TrainerState, decode_state, encode_state
from skillbank.workers.handlers import JobContext

logger = logging.getLogger(__name__)

__all__ = ["StoredCheckpoints"]


class StoredCheckpoints:
    """Run ``run``'s checkpoints, every ``every_steps`` environment steps, in ``ctx``'s
    registry."""

    def __init__(self, ctx: JobContext, run: TrainingRunInfo, every_steps: int) -> None:
        self.ctx = ctx
        self.run = run
        self._every = max(int(every_steps), 0)
        self.store = CheckpointStore(ctx.registry.blobs)
        self.resumed_from: int | None = None
        self.saved = 0

    @property
    def every_steps(self) -> int:
        """Environment steps between two saves (0: none)."""
        return self._every

    def resume(self) -> TrainerState | None:
        """The run's latest saved state, or None (a first attempt, or none saved yet)."""
        found = self.store.latest(self.run.id, "state")
        if found is None:
            return None
        state = decode_state(self.store.read(found))
        if not RunStore(self.ctx.registry.db).resume_at(
            self.run.id, self.ctx.worker_id, state.step
        ):
            self.ctx.lost.set()
            self.ctx.check()
        self.resumed_from = state.step
        logger.info("run %s resumes from its checkpoint at step %d", self.run.id, state.step)
        self.ctx.progress(0.0, f"resuming from the checkpoint at step {state.step}")
        return state

    def save(self, state: TrainerState) -> None:
        """Store ``state`` as the run's latest; :class:`JobAborted` once the job is lost."""
        self.ctx.check()
        saved = self.store.save(
            self.run.id,
            "state",
            encode_state(state),
            step=state.step,
            attempt=self.run.attempts,
            job_id=self.ctx.job.id,
            worker_id=self.ctx.worker_id,
        )
        if saved is None:
            self.ctx.lost.set()
            self.ctx.check()
        self.saved += 1
