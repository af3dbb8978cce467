"""MountainCarContinuous as a world from a file: check_env on the FSPA-wrapped env, and the
whole path of a continuous skill, on a tiny budget (plumbing: no success floor).

The world file ``examples/worlds/mountain_car.toml`` has a Box observation ``[x, v]`` and the
predicates ``top = x > 0.45`` and ``left = x < -0.9``. SAC skills for ``F top`` and ``F left``
are trained on a few hundred steps, uploaded, validated and composed (``top & left``, the
zero-shot extraction over the skills' actors) through the REST API.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from fastapi.testclient import TestClient

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens
from skillbank.runtime import load_policy
from skillbank.sim import FSPAEnv
from skillbank.skills.bundle import save_bundle
from skillbank.skills.config import SACConfig
from skillbank.skills.skill import TrainedSkill, to_bundle, train_skill
from skillbank.worlds import World, get_world
from skillbank.worlds.check import check_world

WORLD_FILE = Path(__file__).parents[2] / "examples" / "worlds" / "mountain_car.toml"
V1 = "/api/v1"


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def world() -> World:
    return get_world(str(WORLD_FILE), files=True)


def test_the_world_passes_check_env_wrapped_with_its_automata(world: World) -> None:
    report = check_world(world, wrap=FSPAEnv, specs=["F top", "F left", "F top & F left"])
    assert report.passed, [c.error for c in report.checks]
    assert [c.spec for c in report.checks] == ["F top", "F left", "F top & F left"]
    assert report.observation.startswith("box layout, 2 values")
    assert {f.name for f in report.frequencies} == {"top", "left"}
    assert report.steps == 1000 and report.episodes >= 1


def test_the_world_layer_keeps_the_envs_own_state_and_ignores_its_termination(
    world: World,
) -> None:
    env = world.make()
    try:
        assert env.signature.dim == 2 and env.episode_steps == 200
        obs, _ = env.reset(seed=3)
        assert obs.shape == (2,) and -0.6 <= obs[0] <= -0.4 and obs[1] == 0.0
        steps, done = 0, False
        while not done:
            obs, _, terminated, truncated, _ = env.step(np.array([1.0], dtype=np.float32))
            steps, done = steps + 1, terminated or truncated
        assert not terminated and steps == 200  # "ignore": only the episode length ends it
    finally:
        env.close()


def tiny_sac(world: World, spec: str) -> TrainedSkill:
    config = SACConfig(
        budget=200,
        learning_starts=100,
        batch_size=32,
        buffer_size=1_000,
        net_arch=(16, 16),
        horizon=200,
        eval_episodes=1,
        replay_keep=200,
        seed=0,
    )
    return train_skill(world.id, spec, config)


def wait(client: TestClient, url: str, timeout: float = 300.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body: dict[str, Any] = client.get(url).json()
        if body["status"] in ("succeeded", "failed"):
            return body
        time.sleep(0.05)
    raise AssertionError(f"{url} did not finish")


def test_sac_skills_train_register_validate_and_compose(world: World, tmp_path: Path) -> None:
    skills = {"top": tiny_sac(world, "F top"), "left": tiny_sac(world, "F left")}
    for skill in skills.values():
        assert skill.world_id == world.id and skill.actor is not None
        assert skill.replay.obs.shape == (200, 2)
    app = create_app(
        Settings(database_url=f"sqlite:///{tmp_path / 'car.db'}", workers=1, chunk_size=65536)
    )
    with TestClient(app) as client:
        headers = {
            "Authorization": f"Bearer {tokens.create_token(app.state.registry.db, ['write'])[0]}"
        }
        for name, skill in skills.items():
            path = tmp_path / f"{name}.zip"
            save_bundle(to_bundle(skill, name), path)
            with open(path, "rb") as fh:
                answer = client.post(
                    f"{V1}/skills", files={"bundle": (path.name, fh)}, headers=headers
                )
            assert answer.status_code == 201, answer.text

        posted = client.post(
            f"{V1}/validations", json={"skill": "top", "episodes": 2}, headers=headers
        )
        assert posted.status_code == 202, posted.text
        validation = wait(client, f"{V1}/validations/{posted.json()['id']}")
        assert validation["status"] == "succeeded", validation["error"]
        report = validation["report"]
        assert report["episodes"] == 2 and report["exact_success"] is None  # no model here
        assert 0.0 <= report["success_rate"] <= 1.0

        posted = client.post(
            f"{V1}/compositions",
            json={"formula": "top & left", "validate": {"episodes": 2}},
            headers=headers,
        )
        assert posted.status_code == 202, posted.text
        job = wait(client, f"{V1}/jobs/{posted.json()['job']['id']}")
        assert job["status"] == "succeeded", job["error"]
        cid = posted.json()["composition"]["id"]
        composition = client.get(f"{V1}/compositions/{cid}").json()
        assert composition["record"]["extraction"]["kind"] == "gpi"
        assert composition["product"]["n_components"] == 2
        validation = wait(client, f"{V1}/validations/{job['result']['validation_id']}")
        assert validation["status"] == "succeeded", validation["error"]
        assert validation["report"]["episodes"] == 2

        download = client.get(f"{V1}/compositions/{cid}/policy")
        assert download.status_code == 200
    app.state.registry.db.dispose()
    policy = load_policy(download.content)
    env = world.make()
    try:
        obs, _ = env.reset(seed=0)
        policy.reset(obs)
        action = policy.act(obs)
        assert np.shape(action) == (1,) and -1.0 <= float(action[0]) <= 1.0
        env.step(action)
    finally:
        env.close()
