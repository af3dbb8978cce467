"""A checkpointer keeping its states in memory, encoded as a training job stores them, and the
way the resume tests stop a training after a save (as a lost worker stops it)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from skillbank.skills.checkpoint import TrainerState, decode_state, encode_state
from skillbank.skills.record import ProgressHook, TrainingProgress


class Interrupted(Exception):
    """The training was stopped (as a lost worker stops it)."""


@dataclass
class Memory:
    """Saves every ``every_steps`` steps into :attr:`saved` (the encoded bytes, with the
    seconds each encoding took); resumes from ``start`` (decoded, refused when it is not of
    ``trainer``, if given)."""

    every_steps: int
    start: bytes | None = None
    trainer: str | None = None
    saved: list[bytes] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)

    def resume(self) -> TrainerState | None:
        return None if self.start is None else decode_state(self.start, self.trainer)

    def save(self, state: TrainerState) -> None:
        began = time.perf_counter()
        self.saved.append(encode_state(state))
        self.seconds.append(time.perf_counter() - began)

    def stop_after(self, saves: int = 1) -> ProgressHook:
        """A progress hook that stops the training once ``saves`` states were saved."""

        def hook(report: TrainingProgress) -> None:
            if len(self.saved) >= saves:
                raise Interrupted

        return hook
