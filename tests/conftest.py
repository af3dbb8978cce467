"""Shared fixtures: small hand-made skill bundles and registry databases (SQLite, PostgreSQL).

``make_bundle(...)`` builds a grid-world skill for a spec (default ``F b``) with a tabular
critic ``table`` of shape ``(n_cells, n_q, 5)`` and a tiny replay buffer. Database fixtures
give each test a fresh database: a SQLite file in ``tmp_path``, or a PostgreSQL database of
the xdist worker's (named after it), emptied after each test for the next one and dropped at
the end.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from backends import (
    POSTGRES_URL,
    DatabasePool,
    migrate_fresh,
    postgres_available,
)

from skillbank.skills.bundle import BundleManifest, SkillBundle

# The apps the tests start skip the server's warm-up (a tenth of a second each, hundreds of
# times); tests/api/test_warmup.py turns it on, and servers started with a clean environment
# (the README's, the cluster's) have it as a user's would.
os.environ.setdefault("SKILLBANK_WARM_UP_SECONDS", "0")

GRID_WORLD = "skillbank/GridWorld-v0"
GRID_CELLS = 8 * 10
GRID_ACTIONS = 5
GRID_PREDICATES = {
    "r": "(1 < x < 3) & (1 < y < 3)",
    "g": "(4 < x < 6) & (4 < y < 6)",
    "b": "(1 < x < 3) & (6 < y < 8)",
}


def grid_signature() -> Any:
    """The grid world's signature: the world's own when skillbank.sim has it."""
    try:
        from skillbank.sim import world_signature

        return world_signature(GRID_WORLD)
    except ImportError:
        from skillbank.spec import StateSignature

        return StateSignature.build(dim=2, fields={"x": 0, "y": 1}, predicates=GRID_PREDICATES)


def fspa_json(spec: str) -> tuple[dict[str, Any], dict[str, Any], int]:
    """(signature dict, FSPA JSON, number of FSPA states) of ``spec`` on the grid world."""
    from skillbank.spec import parse

    signature = grid_signature()
    formula = parse(spec, signature)
    try:
        from skillbank.automata import to_fspa
    except ImportError:  # before the automata package exports it: a stand-in document
        return signature.to_dict(), {"schema_version": 1, "formula": str(formula)}, 2
    fspa = to_fspa(formula, signature)
    return signature.to_dict(), fspa.to_json(), int(fspa.n_states)


TABULAR_ARCH = {
    "n_cells": GRID_CELLS,
    "n_actions": GRID_ACTIONS,
    "width": 8,
    "height": 10,
    "order": "y_major",
}
#: A training record as skillbank.skills.record.TrainingRecord writes it (and reads it back).
TRAINING_RECORD = {
    "algorithm": "tabular_q",
    "budget": 10,
    "wall_time_s": 0.5,
    "eval_episodes": 10,
    "eval_success_rate": 1.0,
    "eval_mean_return": 1.0,
}
ACTOR_ARCH = {
    "obs_dim": 2,
    "action_dim": 1,
    "hidden": [4],
    "activation": "relu",
    "action_low": [-1.0],
    "action_high": [1.0],
}


def _actor_tensors(n_q: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Weights of a small deterministic actor (the layout the skills package rebuilds)."""
    from skillbank.skills.actors import DeterministicActor

    actor = DeterministicActor(2, n_q, 1, [4], np.array([-1.0]), np.array([1.0]))
    return {
        k: v + rng.normal(size=v.shape).astype(np.float32) for k, v in actor.state_dict().items()
    }


def make_bundle(
    name: str = "reach_b",
    spec: str = "F b",
    *,
    n_transitions: int = 16,
    with_actor: bool = False,
    replay_scale: int = 1,
    seed: int = 0,
    fspa: dict[str, Any] | None = None,
) -> SkillBundle:
    """A small, valid grid-world bundle; ``replay_scale`` multiplies the replay rows."""
    signature, built, n_q = fspa_json(spec)
    rng = np.random.default_rng(seed)
    n = n_transitions * replay_scale
    manifest = BundleManifest(
        name=name,
        version_label="test",
        spec=spec,
        world_id=GRID_WORLD,
        signature=signature,
        fspa=built if fspa is None else fspa,
        observation_space={
            "type": "box",
            "shape": [2],
            "low": [0.0, 0.0],
            "high": [7.0, 9.0],
            "dtype": "float32",
        },
        action_space={"type": "discrete", "n": GRID_ACTIONS},
        algorithm="tabular_q",
        config={"algorithm": "tabular_q", "learning_rate": 0.1, "horizon": 200},
        discount=0.95,
        reward_mode="indicator",
        critic={"kind": "tabular", "arch": TABULAR_ARCH | {"n_fspa_states": n_q}},
        actor={"kind": "deterministic", "arch": ACTOR_ARCH | {"n_fspa_states": n_q}}
        if with_actor
        else None,
        training_record=TRAINING_RECORD,
    )
    critic = {"table": rng.random((GRID_CELLS, n_q, GRID_ACTIONS), dtype=np.float32)}
    replay = {
        "obs": rng.integers(0, 8, (n, 2)).astype(np.float32),
        "actions": rng.integers(0, GRID_ACTIONS, n).astype(np.int64),
        "rewards": rng.random(n, dtype=np.float32),
        "next_obs": rng.integers(0, 8, (n, 2)).astype(np.float32),
        "terminated": rng.random(n) < 0.1,
        "fspa_q": rng.integers(0, n_q, n).astype(np.int64),
        "fspa_next_q": rng.integers(0, n_q, n).astype(np.int64),
    }
    actor = _actor_tensors(n_q, rng) if with_actor else None
    return SkillBundle(manifest, critic, actor, replay, {"returns": [1.0, 2.0]})


@pytest.fixture
def bundle_factory() -> Callable[..., SkillBundle]:
    """``make_bundle`` as a fixture, for tests in other directories."""
    return make_bundle


@pytest.fixture(scope="session")
def postgres_ok() -> bool:
    """Whether the PostgreSQL test server answers."""
    return postgres_available()


@pytest.fixture(scope="session")
def pg_pool(postgres_ok: bool) -> Iterator[DatabasePool]:
    """This worker's PostgreSQL test databases, emptied and reused from test to test."""
    pool = DatabasePool()
    try:
        yield pool
    finally:
        if postgres_ok:
            pool.close()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def database_url(
    request: pytest.FixtureRequest, tmp_path: Any, postgres_ok: bool, pg_pool: DatabasePool
) -> Iterator[str]:
    """URL of a fresh, empty database, once per backend."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'registry.db'}"
        return
    if not postgres_ok:
        if os.environ.get("SKILLBANK_REQUIRE_POSTGRES"):
            pytest.fail(f"PostgreSQL not reachable at {POSTGRES_URL} (required in CI)")
        pytest.skip(f"PostgreSQL not reachable at {POSTGRES_URL}")
    name, url = pg_pool.take()
    try:
        yield url
    finally:
        pg_pool.give_back(name)


@pytest.fixture
def registry(database_url: str) -> Iterator[Any]:
    """A migrated registry on a fresh database, with small chunks (multi-chunk blobs)."""
    from skillbank.registry import Database, Registry

    migrate_fresh(database_url)
    db = Database(database_url)
    try:
        yield Registry(db, chunk_size=64 * 1024)
    finally:
        db.dispose()


@pytest.fixture(scope="session")
def tiny_sac() -> Callable[..., Any]:
    """``tiny_sac(**options)``: a SAC config whose budget checks a pipeline on the plates world,
    not a success rate."""
    from skillbank.skills.config import SACConfig

    def make(**options: Any) -> SACConfig:
        base: dict[str, Any] = {
            "budget": 300,
            "learning_starts": 100,
            "batch_size": 32,
            "net_arch": (32, 32),
            "eval_episodes": 1,
        }
        return SACConfig(**{**base, **options})

    return make


#: What a downloaded policy must run without: the rest of skillbank's stack.
HEAVY_IMPORTS = (
    "lark",
    "safetensors",
    "sqlalchemy",
    "fastapi",
    "pydantic",
    "gymnasium",
    "pybullet",
    "stable_baselines3",
    "alembic",
    "skillbank.spec",
    "skillbank.automata",
    "skillbank.sim",
    "skillbank.registry",
    "skillbank.api",
    "skillbank.compose",
    "skillbank.skills.shaped",
)


@pytest.fixture(scope="session")
def without_heavy_imports() -> Callable[..., str]:
    """``run(script, stdin, also=())``: run ``script`` in a fresh interpreter where importing
    any of :data:`HEAVY_IMPORTS` (and of ``also``) fails; returns its standard output."""
    import subprocess
    import sys
    import textwrap

    guard = textwrap.dedent(
        """
        import importlib.abc, sys
        BLOCKED = {blocked!r}
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if any(name == b or name.startswith(b + ".") for b in BLOCKED):
                    raise ImportError("blocked: " + name)
                return None
        sys.meta_path.insert(0, Block())
        """
    )

    def run(script: str, stdin: str = "", also: tuple[str, ...] = ()) -> str:
        code = guard.format(blocked=(*HEAVY_IMPORTS, *also)) + textwrap.dedent(script)
        out = subprocess.run(
            [sys.executable, "-c", code],
            input=stdin,
            capture_output=True,
            text=True,
            check=True,
            timeout=120,
        )
        return out.stdout

    return run
