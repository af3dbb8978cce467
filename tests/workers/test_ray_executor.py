"""A composition job through a local Ray instance, and a Ray worker that dies mid-job."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from backends import migrate_fresh

from skillbank.api.submit import submit_composition
from skillbank.registry import Database, Registry
from skillbank.registry.compositions import CompositionStore
from skillbank.registry.jobs import JobInfo, JobStore
from skillbank.runtime import load_policy
from skillbank.skills.bundle import SkillBundle, save_bundle
from skillbank.workers import Handler, JobContext, Timing

# one Ray instance for the module: its tests run in one xdist worker
pytestmark = [pytest.mark.ray, pytest.mark.xdist_group("ray-executor")]

FAST = Timing(poll_interval=0.05, heartbeat_s=0.5, stale_after_s=60.0, recover_every_s=5.0)


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    # test handlers travel to Ray workers by value (this module is not importable there)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        yield ray
    finally:
        ray.shutdown()


@pytest.fixture
def file_registry(tmp_path: Path) -> Iterator[Registry]:
    url = f"sqlite:///{tmp_path / 'ray.db'}"
    migrate_fresh(url)
    db = Database(url)
    try:
        yield Registry(db, chunk_size=64 * 1024)
    finally:
        db.dispose()


def _wait(store: JobStore, job_id: str, timeout: float = 60.0) -> JobInfo:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if (job := store.get(job_id)).done:
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} is still {store.get(job_id).status}")


def _die(ctx: JobContext) -> dict[str, Any]:
    ctx.progress(0.2, "about to die")
    os._exit(7)


def test_a_composition_job_runs_as_a_ray_task(
    ray_instance: Any,
    file_registry: Registry,
    grid_bundles: dict[str, SkillBundle],
    tmp_path: Path,
) -> None:
    from skillbank.workers.ray_executor import RayExecutor

    for name in ("phi1", "phi2"):
        save_bundle(grid_bundles[name], tmp_path / f"{name}.zip")
        file_registry.register_bundle(tmp_path / f"{name}.zip")
    submission = submit_composition(file_registry, "phi1 | phi2")
    job_id = submission.composition.job.id if submission.composition.job else ""
    store = JobStore(file_registry.db)
    with RayExecutor(file_registry, timing=FAST):
        job = _wait(store, job_id)
    assert job.status == "succeeded", job.error
    assert job.worker_id is not None and job.worker_id.startswith("ray@")
    composition = CompositionStore(file_registry).get(submission.composition.id)
    assert composition.status == "succeeded"
    assert composition.product is not None and composition.product["acceptance"] == "0 | 1"
    policy = load_policy(CompositionStore(file_registry).policy_bytes(composition.id))
    assert policy.manifest["formula"] == "phi1@1 | phi2@1"


def test_a_job_whose_ray_worker_dies_is_failed(ray_instance: Any, file_registry: Registry) -> None:
    from skillbank.workers.ray_executor import RayExecutor

    failures: list[str] = []

    def remember(_registry: Registry, _job: JobInfo, error: str) -> None:
        failures.append(error)

    store = JobStore(file_registry.db)
    job = store.create("test.die", {})
    handlers: dict[str, Handler] = {"test.die": Handler(_die, remember)}
    with RayExecutor(file_registry, handlers=handlers, timing=FAST):
        done = _wait(store, job.id)
    assert done.status == "failed"
    assert done.error is not None and done.error.startswith("worker lost: Ray task of ray@")
    assert done.message.startswith("worker lost")
    assert failures == [done.error]


def _where(ctx: JobContext) -> dict[str, Any]:
    return {"pid": os.getpid()}


def test_the_executor_warms_each_node_and_jobs_then_run_in_the_warm_worker(
    ray_instance: Any, file_registry: Registry
) -> None:
    from skillbank.workers.ray_executor import RayExecutor

    node = ray_instance.get_runtime_context().get_node_id()
    store = JobStore(file_registry.db)
    handlers: dict[str, Handler] = {"test.where": Handler(_where)}
    with RayExecutor(file_registry, handlers=handlers, timing=FAST) as executor:
        deadline = time.monotonic() + 120
        while node not in executor.warm_workers:
            assert time.monotonic() < deadline, "the node was not warmed"
            time.sleep(0.05)
        assert executor.warmed == {node}
        job = store.create("test.where", {})
        done = _wait(store, job.id)
        assert done.status == "succeeded", done.error
        # the job ran in the worker the warm-up loaded (one CPU: the one worker Ray reuses)
        assert done.result == {"pid": executor.warm_workers[node]}
        # a node already warm is not warmed again
        executor._warm_nodes(None)
        assert executor.warmed == {node}


def test_an_executor_told_not_to_warm_submits_no_warm_up(
    ray_instance: Any, file_registry: Registry
) -> None:
    from skillbank.workers.ray_executor import RayExecutor

    store = JobStore(file_registry.db)
    handlers: dict[str, Handler] = {"test.where": Handler(_where)}
    with RayExecutor(file_registry, handlers=handlers, timing=FAST, warm=False) as executor:
        job = store.create("test.where", {})
        assert _wait(store, job.id).status == "succeeded"
        assert executor.warmed == set() and executor.warm_workers == {}


def test_an_in_memory_database_cannot_reach_ray_workers() -> None:
    from skillbank.errors import ConfigError
    from skillbank.workers.ray_executor import RayExecutor

    db = Database("sqlite://")
    try:
        with pytest.raises(ConfigError, match="not memory"):
            RayExecutor(Registry(db))
    finally:
        db.dispose()
