"""A trainer's state as bytes, to resume a training where it stopped.

A :class:`TrainerState` is named numpy arrays (weights, optimiser moments, replay buffer,
episode positions) and a JSON object (counters, random generators' states, the trainer's
name and config), written as one ``.npz`` archive whose JSON sits in a ``uint8`` array:
:func:`decode_state` reads it with ``allow_pickle=False``, so loading a checkpoint never
unpickles anything.

A trainer that supports checkpoints takes a :class:`Checkpointer`: it asks it once for the
state to resume from, and hands it its state every ``every_steps`` environment steps, at an
episode boundary of its own (the tabular learner's parallel episodes keep their positions in
the state, so any step is one).
"""

from __future__ import annotations

import io
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from skillbank.errors import ArtifactError

__all__ = ["STATE_SCHEMA", "Checkpointer", "TrainerState", "decode_state", "encode_state"]

#: The schema version of an encoded state; a state of another version is refused.
STATE_SCHEMA = 1
_META = "__meta__"


@dataclass(frozen=True)
class TrainerState:
    """A trainer at ``step`` (environment steps done): its arrays and its JSON facts."""

    trainer: str
    step: int
    arrays: Mapping[str, NDArray[Any]]
    meta: Mapping[str, Any] = field(default_factory=dict)


class Checkpointer(Protocol):
    """Where a trainer's states go, and the one it resumes from."""

    @property
    def every_steps(self) -> int:
        """Environment steps between two saves (0: never save)."""
        ...

    def resume(self) -> TrainerState | None:
        """The state to resume from, or None to start afresh."""
        ...

    def save(self, state: TrainerState) -> None:
        """Keep ``state`` (what it raises stops the training)."""
        ...


def encode_state(state: TrainerState) -> bytes:
    """``state`` as an ``.npz`` archive (numeric arrays only, uncompressed: weights hardly
    compress)."""
    facts = {"schema": STATE_SCHEMA, "trainer": state.trainer, "step": int(state.step)}
    meta = json.dumps({**facts, "meta": dict(state.meta)}, sort_keys=True).encode()
    arrays: dict[str, NDArray[Any]] = {}
    for name, value in state.arrays.items():
        array = np.ascontiguousarray(value)
        if array.dtype.kind not in "biuf" or name == _META:
            raise ArtifactError(f"state array {name!r} of dtype {array.dtype} cannot be saved")
        arrays[name] = array
    buf = io.BytesIO()
    arrays[_META] = np.frombuffer(meta, dtype=np.uint8)
    np.savez(buf, allow_pickle=False, **arrays)
    return buf.getvalue()


def decode_state(data: bytes, trainer: str | None = None) -> TrainerState:
    """The state :func:`encode_state` wrote (nothing unpickled); :class:`ArtifactError` for
    anything else, or a state of another trainer than ``trainer``."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        meta = json.loads(bytes(arrays.pop(_META)).decode())
    except (OSError, ValueError, KeyError, UnicodeDecodeError) as exc:
        raise ArtifactError(f"not a trainer checkpoint: {exc}") from None
    if not isinstance(meta, dict):
        raise ArtifactError("not a trainer checkpoint: its facts are no JSON object")
    if meta.get("schema") != STATE_SCHEMA:
        raise ArtifactError(f"a checkpoint of schema {meta.get('schema')!r}, not {STATE_SCHEMA}")
    if trainer is not None and meta.get("trainer") != trainer:
        raise ArtifactError(f"a checkpoint of {meta.get('trainer')!r}, not of {trainer!r}")
    return TrainerState(str(meta["trainer"]), int(meta["step"]), arrays, dict(meta["meta"]))
