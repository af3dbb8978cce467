"""Trainings on a real Ray cluster: a head and a second node joined with ``ray start
--address`` (one CPU each, token authentication on), a server on PostgreSQL running its jobs on
the cluster. Seeds run on both nodes; the second node is stopped mid-training (by its process
group) and its seed resumes on the head from its checkpoint; the version registered is the one
a local run of the same seeds chooses, and nothing is half-stored."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
import sqlalchemy as sa
from backends import create_pg_database, drop_pg_database, fresh_database_name, postgres_available
from ray_cluster import RayCluster
from serving import Server, cli, server_env

from skillbank.compose.package import skill_policy_bytes
from skillbank.compose.validate import ValidationOptions, validate_policy
from skillbank.registry import Database, Registry
from skillbank.registry.checkpoints import CheckpointStore
from skillbank.registry.models import BlobRow, VersionRow
from skillbank.skills.config import TabularQConfig
from skillbank.skills.skill import skill_from_bundle, to_bundle, train_skill
from skillbank.workers.composition_job import load_operand_bundle

pytestmark = [pytest.mark.e2e, pytest.mark.ray, pytest.mark.xdist_group("ray_cluster")]

GRID = "skillbank/GridWorld-v0"
SEEDS = [0, 1, 2]
CONFIG = {"n_envs": 16, "eval_episodes": 20}
BUDGET = 400_000  # several seconds a seed: long enough to stop a node mid-way
VALIDATE = {"episodes": 60, "seed": 5000, "n_envs": 10}
BODY = {
    "world": "grid",
    "spec": "F r & F g",
    "name": "reach_rg",
    "config": CONFIG,
    "budget": BUDGET,
    "seeds": SEEDS,
    "validate": VALIDATE,
}


@pytest.fixture
def postgres_url() -> Iterator[str]:
    if not postgres_available():
        if os.environ.get("SKILLBANK_REQUIRE_POSTGRES"):
            pytest.fail("PostgreSQL not reachable (required in CI)")
        pytest.skip("PostgreSQL not reachable")
    name = fresh_database_name("cluster")
    url = create_pg_database(name)
    try:
        yield url
    finally:
        drop_pg_database(name)


@pytest.fixture
def cluster() -> Iterator[RayCluster]:
    pytest.importorskip("ray")
    nodes = RayCluster()
    try:
        nodes.start_head()
        nodes.add_node()
        nodes.wait_alive(2)
        yield nodes
    finally:
        nodes.stop()


def local_choice() -> tuple[int, dict[int, int], Any]:
    """What a local run of the same seeds chooses: (seed, successes by seed, its table)."""
    options = ValidationOptions.from_dict(dict(VALIDATE))
    outcomes: dict[int, tuple[tuple[float, float, int], int, Any]] = {}
    for seed in SEEDS:
        config = TabularQConfig(n_updates=BUDGET, seed=seed, **CONFIG)
        skill = train_skill(GRID, BODY["spec"], config)
        report = validate_policy(skill_policy_bytes(to_bundle(skill, "reach_rg")), options)
        key = (report.success_rate, skill.record.eval_success_rate, -seed)
        outcomes[seed] = (key, report.successes, skill.critic.state_dict()["table"])
    best = max(outcomes, key=lambda s: outcomes[s][0])
    return best, {s: o[1] for s, o in outcomes.items()}, outcomes[best][2]


def _get(server: Server, path: str) -> dict[str, Any]:
    answer = httpx.get(f"{server.url}/api/v1{path}", timeout=30)
    answer.raise_for_status()
    result: dict[str, Any] = answer.json()
    return result


def wait_for_second_node_checkpoint(
    server: Server, registry: Registry, training_id: str, second: str
) -> dict[str, Any]:
    """The run on the second node, once it saved a checkpoint (mid-training)."""
    checkpoints = CheckpointStore(registry.blobs)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        for run in _get(server, f"/trainings/{training_id}")["runs"]:
            if run["node_id"] == second and checkpoints.latest(run["id"], "state") is not None:
                assert run["steps_done"] < BUDGET, "the seed finished before the node was stopped"
                return run
        time.sleep(0.05)
    raise AssertionError("no seed on the second node saved a checkpoint")


def wait_done(server: Server, training_id: str, timeout: float = 900.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        training = _get(server, f"/trainings/{training_id}")
        if training["status"] in ("succeeded", "failed", "cancelled"):
            return training
        time.sleep(0.5)
    raise AssertionError(f"training {training_id} did not finish")


def test_seeds_spread_over_two_nodes_and_a_stopped_node_s_seed_resumes_on_the_head(
    cluster: RayCluster, postgres_url: str
) -> None:
    env = server_env(
        postgres_url,
        executor="ray",
        ray_address=cluster.address,
        workers=2,
        checkpoint_steps=20_000,
    )
    env["RAY_AUTH_TOKEN_PATH"] = cluster.env["RAY_AUTH_TOKEN_PATH"]
    cli(env, "db", "upgrade")
    token = json.loads(cli(env, "token", "create", "--scope", "write", "--json"))["token"]
    head, second = (cluster.node_ids()[n.port][0] for n in cluster.nodes)
    server = Server(env)
    server.start()
    db = Database(postgres_url)
    registry = Registry(db)
    try:
        answer = httpx.post(
            f"{server.url}/api/v1/trainings",
            json=BODY,
            headers={"Authorization": f"Bearer {token}"},
            timeout=60,
        )
        assert answer.status_code == 202, answer.text
        training_id = answer.json()["id"]
        victim = wait_for_second_node_checkpoint(server, registry, training_id, second)
        cluster.kill(cluster.nodes[1])
        done = wait_done(server, training_id)
        assert done["status"] == "succeeded", done["error"]
        runs = {r["seed"]: r for r in done["runs"]}
        # where the work went: both nodes, from the records
        ran_on = {h["node_id"] for r in runs.values() for h in r["history"]}
        assert ran_on == {head, second}
        resumed = runs[victim["seed"]]
        assert resumed["attempts"] == 2 and resumed["node_id"] == head
        first, again = resumed["history"]
        assert first["node_id"] == second and first["ended"].startswith("worker lost: ")
        assert again["node_id"] == head and again["resumed_from"] > 0
        assert resumed["result"]["resumed_from"] == again["resumed_from"]
        # the same choice and the same skill as a local run of the same seeds
        best, successes, table = local_choice()
        assert [s for s, r in runs.items() if r["result"].get("selected")] == [best]
        assert {s: r["result"]["selection"]["successes"] for s, r in runs.items()} == successes
        version = registry.get_version("reach_rg", done["version"])
        assert version.lineage is not None and version.lineage["selected_seed"] == best
        stored = skill_from_bundle(load_operand_bundle(registry, "reach_rg", version.version))
        np.testing.assert_allclose(stored.critic.state_dict()["table"], table)
        # its validation, queued with it, ran on the cluster and agrees with the choice
        validation_id = done["validation_id"]
        deadline = time.monotonic() + 300
        while (validation := _get(server, f"/validations/{validation_id}"))["status"] not in (
            "succeeded",
            "failed",
        ):
            assert time.monotonic() < deadline, "the validation did not finish"
            time.sleep(0.5)
        assert validation["status"] == "succeeded"
        assert validation["report"]["successes"] == successes[best]
        # nothing half-stored: one version, no checkpoint kept, no blob but the version's
        with db.session() as s:
            assert s.execute(sa.select(sa.func.count()).select_from(VersionRow)).scalar_one() == 1
        assert CheckpointStore(registry.blobs).of_training(training_id) == ()
        registry.gc(grace_seconds=0)
        with db.session() as s:
            blobs = set(s.execute(sa.select(BlobRow.sha256)).scalars())
        assert blobs == {a.sha256 for a in version.artifacts}
    finally:
        server.stop()
        db.dispose()
