"""UI fixtures: the grid demo's skills as bundles, and an app holding the demo's registry.

``demo_bundles`` trains the demo's skills by tabular Q-learning with a quarter of the demo's
updates (about a second each); ``ui`` serves them from an app in a TestClient (one job worker)
after :func:`ui_registry.populate`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from ui_registry import EPISODES, GRID, UI, UI_SKILLS, populate

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens


@pytest.fixture(scope="session")
def demo_bundles(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The demo's grid skills as bundle zips (the demo's configs, fewer updates)."""
    from skillbank.demo.grid import GRID as CASE
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.skill import to_bundle, train_skill

    out = tmp_path_factory.mktemp("demo-bundles")
    paths = {}
    for name in UI_SKILLS:
        trained = CASE.skills[name]
        assert trained is not None
        spec, config = trained
        quick = dataclasses.replace(config, n_updates=1_000_000, eval_episodes=EPISODES)
        skill = train_skill(GRID, spec, quick, show_progress_bar=False)
        paths[name] = out / f"{name}.zip"
        save_bundle(to_bundle(skill, name, "demo"), paths[name])
    return paths


@pytest.fixture(scope="module")
def ui(tmp_path_factory: pytest.TempPathFactory, demo_bundles: dict[str, Path]) -> Iterator[UI]:
    """The app on SQLite with the demo's skills, a composition and validations."""
    tmp = tmp_path_factory.mktemp("ui-registry")
    settings = Settings(
        database_url=f"sqlite:///{tmp / 'registry.db'}",
        workers=1,
        temp_dir=str(tmp / "registry-tmp"),
    )
    app = create_app(settings)
    secret, _ = tokens.create_token(app.state.registry.db, ["read", "write"], "ui-tests")
    with TestClient(app) as client:
        yield UI(client, populate(client, secret, demo_bundles), settings)
    app.state.registry.db.dispose()
