"""Operand bundles read straight from their blobs: the registered bundle, every file verified,
the replay buffer kept only when asked for."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sqlalchemy as sa

from skillbank.errors import ArtifactError
from skillbank.registry.models import BlobChunkRow
from skillbank.skills.bundle import REPLAY_FILE, SkillBundle, load_bundle, save_bundle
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


@pytest.mark.parametrize("replay_data", [True, False])
def test_a_corrupt_replay_buffer_fails_the_load_even_when_it_is_not_kept(
    registry: Any,
    register: Callable[[SkillBundle], Any],
    grid_bundles: dict[str, SkillBundle],
    replay_data: bool,
) -> None:
    version = register(grid_bundles["phi2"])
    (replay,) = [a for a in version.artifacts if a.filename == REPLAY_FILE]
    with registry.session(write=True) as s:
        data = s.execute(
            sa.select(BlobChunkRow.data).where(
                BlobChunkRow.blob_sha256 == replay.sha256, BlobChunkRow.seq == 0
            )
        ).scalar_one()
        s.execute(
            sa.update(BlobChunkRow)
            .where(BlobChunkRow.blob_sha256 == replay.sha256, BlobChunkRow.seq == 0)
            .values(data=bytes(len(data)))
        )
    with pytest.raises(ArtifactError, match="corrupt"):
        load_operand_bundle(registry, version.name, version.version, replay_data=replay_data)
