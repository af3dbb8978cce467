"""A bundle whose models cannot be rebuilt is refused before anything is stored."""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from skillbank.errors import ArtifactError, SkillNotFoundError
from skillbank.skills.bundle import MANIFEST_FILE, SkillBundle, save_bundle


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
    save_bundle(good, tmp_path / "good.zip")
    # The bad manifest is written as another tool would, outside the manifest model.
    path = tmp_path / "bad.zip"
    with zipfile.ZipFile(tmp_path / "good.zip") as src, zipfile.ZipFile(path, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == MANIFEST_FILE:
                data = json.dumps({**json.loads(data), **change}).encode()
            dst.writestr(info, data)
    with pytest.raises(ArtifactError, match="cannot be rebuilt"):
        registry.register_bundle(path)
    with pytest.raises(SkillNotFoundError):
        registry.get_skill(good.manifest.name)
    assert registry.register_bundle(tmp_path / "good.zip").version == 1
