"""Operand bundles read straight from their blobs: the registered bundle, every file it reads
verified, the replay buffer read (and kept) only when asked for."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa

from skillbank.errors import ArtifactError
from skillbank.registry.models import BlobChunkRow
from skillbank.skills.bundle import (
    CRITIC_FILE,
    REPLAY_FILE,
    SkillBundle,
    load_bundle,
    save_bundle,
)
from skillbank.workers.composition_job import load_operand_bundle


def _same_arrays(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_an_operand_read_from_its_blobs_is_the_registered_bundle(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
    tmp_path: Path,
) -> None:
    save_bundle(grid_bundles["phi1"], tmp_path / "phi1.zip")
    original = load_bundle(tmp_path / "phi1.zip")
    version = register(original)
    loaded = load_operand_bundle(registry, version.name, version.version)
    assert loaded.manifest == original.manifest
    assert _same_arrays(loaded.critic, original.critic)
    assert _same_arrays(loaded.replay, original.replay)
    light = load_operand_bundle(registry, version.name, version.version, replay_data=False)
    assert _same_arrays(light.critic, original.critic)
    for key, values in original.replay.items():  # declared shapes and dtypes, no data kept
        assert light.replay[key].shape == values.shape
        assert light.replay[key].dtype == values.dtype
        assert not light.replay[key].any()


def _corrupt(registry: Any, version: Any, filename: str) -> None:
    """Zero the first stored chunk of one of the version's files."""
    (stored,) = [a for a in version.artifacts if a.filename == filename]
    chunk = (BlobChunkRow.blob_sha256 == stored.sha256) & (BlobChunkRow.seq == 0)
    with registry.session(write=True) as s:
        data = s.execute(sa.select(BlobChunkRow.data).where(chunk)).scalar_one()
        s.execute(sa.update(BlobChunkRow).where(chunk).values(data=bytes(len(data))))


def test_a_corrupt_replay_buffer_fails_the_load_that_reads_it_only(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
) -> None:
    version = register(grid_bundles["phi2"])
    _corrupt(registry, version, REPLAY_FILE)
    with pytest.raises(ArtifactError, match="corrupt"):
        load_operand_bundle(registry, version.name, version.version)
    # a composition without actor extraction does not read the replay buffer
    light = load_operand_bundle(registry, version.name, version.version, replay_data=False)
    assert _same_arrays(light.critic, grid_bundles["phi2"].critic)


def test_a_corrupt_critic_fails_every_load(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
) -> None:
    version = register(grid_bundles["phi1"])
    _corrupt(registry, version, CRITIC_FILE)
    for replay_data in (True, False):
        with pytest.raises(ArtifactError, match="corrupt"):
            load_operand_bundle(registry, version.name, version.version, replay_data=replay_data)
