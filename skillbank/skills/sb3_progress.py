"""Training progress of a Stable-Baselines3 run: a tqdm bar, episode returns, a user's hook.

Importing this module imports SB3 and tqdm.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

from skillbank.skills.record import HOOK_EVERY_S, ProgressHook, TrainingProgress


class ProgressCallback(BaseCallback):
    """An SB3 callback: tqdm bar, episode returns, and the user's hook every 1% of the run (and
    at least every :data:`~skillbank.skills.record.HOOK_EVERY_S` seconds).

    What the hook raises goes through SB3's ``learn`` to its caller: a job stops this way.

    ``steps[i]`` and ``returns[i]`` are the step count and return at the end of episode ``i``
    (from SB3's ``Monitor``), the record's return curve.

    :param total: the run's step budget.
    :param hook: called with a :class:`TrainingProgress` every 1% of ``total`` and at least
        every :data:`~skillbank.skills.record.HOOK_EVERY_S` seconds.
    :param show_bar: show the tqdm bar.
    """

    def __init__(self, total: int, hook: ProgressHook | None, show_bar: bool) -> None:
        super().__init__()
        self.total = total
        self.hook = hook
        self.show_bar = show_bar
        self.steps: list[int] = []
        self.returns: list[float] = []
        self.bar: Any = None
        self.every = max(1, total // 100)
        #: the steps done before this run began (a resumed run's)
        self.initial = 0
        self._reported = time.monotonic()

    def _on_training_start(self) -> None:
        self.bar = tqdm(
            total=self.total,
            initial=self.initial,
            disable=not self.show_bar,
            desc="training",
            unit="step",
        )

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.steps.append(int(self.num_timesteps))
                self.returns.append(float(info["episode"]["r"]))
        self.bar.update(1)
        if self.hook is None:
            return True
        now = time.monotonic()
        if self.num_timesteps % self.every == 0 or now - self._reported >= HOOK_EVERY_S:
            self._reported = now
            recent = float(np.mean(self.returns[-50:])) if self.returns else None
            self.hook(TrainingProgress(int(self.num_timesteps), self.total, recent))
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


def progress_callback(total: int, hook: ProgressHook | None, show_bar: bool) -> ProgressCallback:
    """A :class:`ProgressCallback` for a run of ``total`` steps."""
    return ProgressCallback(total, hook, show_bar)
