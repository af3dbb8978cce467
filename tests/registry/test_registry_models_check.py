"""A bundle whose models cannot be rebuilt is refused before anything is stored."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from skillbank.errors import ArtifactError, SkillNotFoundError
from skillbank.skills.bundle import SkillBundle, save_bundle


@pytest.mark.parametrize(
    "change",
    [
        {"critic": {"kind": "tabular", "arch": {"n_cells": 80, "width": 8, "height": 10}}},
        {"config": {"algorithm": "tabular_q", "learning_rat": 0.1}},
        {"algorithm": "ppo", "config": {}},
    ],
)
def test_unbuildable_models_are_refused(
    registry: Any,
    bundle_factory: Callable[..., SkillBundle],
    tmp_path: Path,
    change: dict[str, Any],
) -> None:
    good = bundle_factory()
    manifest = good.manifest.model_copy(update=change)
    bad = SkillBundle(manifest, good.critic, good.actor, good.replay, good.metrics)
    path = tmp_path / "bad.zip"
    save_bundle(bad, path)
    with pytest.raises(ArtifactError, match="cannot be rebuilt"):
        registry.register_bundle(path)
    with pytest.raises(SkillNotFoundError):
        registry.get_skill(manifest.name)
    save_bundle(good, tmp_path / "good.zip")
    assert registry.register_bundle(tmp_path / "good.zip").version == 1
