"""What a SAC fine-tuning's checkpoints keep beside SB3's own state.

A SAC fine-tuning saves checkpoints during its SAC steps only (a lost attempt during the warm
start or the behaviour steps starts again; they are a small share of the budget). Beside
SB3's state (:mod:`skillbank.skills.sb3_checkpoint`) each state keeps, as its ``extra``:

* the best evaluated model so far (its success, its step count and the skill itself, as the
  bytes of a skill bundle, read back through the bundle's checks: nothing unpickled),
* the actor the anchor pulls towards (the warm-started actor's weights),
* the steps the behaviour phase took, the evaluation and snapshot points still to come, and
  the report so far (JSON).
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from skillbank.skills.bundle import load_bundle, save_bundle
from skillbank.skills.skill import TrainedSkill, skill_from_bundle, to_bundle

__all__ = ["plain", "skill_bytes", "skill_of"]


def skill_bytes(skill: TrainedSkill) -> NDArray[np.uint8]:
    """``skill`` as a bundle's zip bytes, in an array a checkpoint holds."""
    with tempfile.TemporaryDirectory(prefix="skillbank-finetune-") as tmp:
        path = Path(tmp) / "best.zip"
        save_bundle(to_bundle(skill, "best"), path)
        return np.frombuffer(path.read_bytes(), dtype=np.uint8).copy()


def skill_of(data: NDArray[np.uint8]) -> TrainedSkill:
    """The skill :func:`skill_bytes` wrote (the bundle verified as any upload is)."""
    return skill_from_bundle(load_bundle(bytes(np.asarray(data, dtype=np.uint8))))


def plain(value: Any) -> Any:
    """``value`` with numpy scalars and arrays as Python numbers and lists (JSON-safe)."""

    def default(item: Any) -> Any:
        if isinstance(item, np.ndarray | np.generic):
            return item.tolist()
        raise TypeError(f"{type(item).__name__} is not JSON-safe")

    return json.loads(json.dumps(value, default=default))
