"""Fixtures of the workers tests: composable grid-world skills (value iteration, tabular)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from skillbank.skills.bundle import SkillBundle, save_bundle

GRID = "skillbank/GridWorld-v0"


def train_grid_bundle(name: str, spec: str, discount: float = 0.95) -> SkillBundle:
    """An exactly solved grid-world skill as a bundle (tabular critic; a fraction of a second)."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(discount=discount, tol=1e-6, eval_episodes=4)
    bundle: SkillBundle = to_bundle(train_skill(GRID, spec, config), name)
    return bundle


@pytest.fixture(scope="session")
def grid_bundles() -> dict[str, SkillBundle]:
    """The thesis' phi_1 = F r & F g and phi_2 = F b, and phi_2 at another discount."""
    return {
        "phi1": train_grid_bundle("phi1", "F r & F g"),
        "phi2": train_grid_bundle("phi2", "F b"),
        "far": train_grid_bundle("far", "F b", discount=0.9),
    }


@pytest.fixture
def register(registry: Any, tmp_path: Path) -> Callable[[SkillBundle], Any]:
    """Register a bundle in the test's registry; the stored version."""
    count = iter(range(1_000_000))

    def _register(bundle: SkillBundle) -> Any:
        path = tmp_path / f"bundle-{next(count)}.zip"
        save_bundle(bundle, path)
        return registry.register_bundle(path)

    return _register
