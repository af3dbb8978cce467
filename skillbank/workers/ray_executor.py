"""The Ray executor: each claimed job runs as a Ray task that opens its own database connection.

A dispatcher thread in this process claims jobs (never more than ``max_in_flight`` at once)
and submits each as a task; the task rebuilds a :class:`Registry` from the database URL and
runs the job with :func:`run_job` exactly as a local worker would (heartbeats, progress,
failure handling). The dispatcher beats for its tasks while they are pending, and a task
that dies with its worker (a crashed or killed Ray worker) fails its job as "worker lost".
Ray never retries a task by itself: the job store does. A job lost with its task is failed
with the reason, except a training run with attempts left, which is queued again and resumes
from its last checkpoint on whichever node takes it (:func:`~skillbank.workers.runner.lose_job`).

``address`` connects to a running cluster (``SKILLBANK_RAY_ADDRESS``); without it a local
Ray instance is started (``ray.init(num_cpus=1, include_dashboard=False)``) and shut down
with the executor. The database must be reachable from the Ray workers: a PostgreSQL URL,
or a SQLite file on the same machine (never ``sqlite://`` in memory).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import ray

from skillbank.budget import WorkLimits
from skillbank.errors import ConfigError
from skillbank.registry import Database, Registry
from skillbank.registry.jobs import JobInfo, JobStore
from skillbank.workers.executor import Executor, Timing
from skillbank.workers.handlers import Handler
from skillbank.workers.identity import ProcessIdentity
from skillbank.workers.runner import describe_error, lose_job, run_job

logger = logging.getLogger(__name__)

#: seconds between looks for nodes that joined the cluster (to warm them)
NODES_EVERY_S = 30.0


@dataclass(frozen=True)
class DatabaseSpec:
    """How a Ray task reaches the registry: the URL and the store's parameters."""

    url: str
    chunk_size: int
    busy_timeout_ms: int = 30_000
    limits: WorkLimits = field(default_factory=WorkLimits)

    @classmethod
    def of(cls, registry: Registry) -> DatabaseSpec:
        """The spec of a registry's database; refuses an in-memory SQLite database."""
        db = registry.db
        if db.is_sqlite and db.url.database in (None, "", ":memory:"):
            raise ConfigError("the Ray executor needs a database its workers can open, not memory")
        return cls(
            db.url.render_as_string(hide_password=False),
            registry.blobs.chunk_size,
            limits=registry.limits,
        )


def set_torch_threads() -> int:
    """Torch's intra-op threads set to the CPUs Ray gave this task (Ray sets
    OMP_NUM_THREADS=1 in its workers, which torch would otherwise follow); how many."""
    import torch  # noqa: PLC0415 (the jobs load torch; the executor itself need not)

    assigned: dict[str, float] = ray.get_runtime_context().get_assigned_resources()  # type: ignore[no-untyped-call]
    cpus = assigned.get("CPU", 1.0)
    threads = max(int(cpus), 1)
    torch.set_num_threads(threads)
    return threads


def run_remote(
    spec: DatabaseSpec,
    job_id: str,
    worker_id: str,
    handlers: Mapping[str, Handler],
    heartbeat_s: float,
) -> str:
    """The body of a Ray task: run one claimed job against its own connection; its status."""
    set_torch_threads()
    db = Database(spec.url, busy_timeout_ms=spec.busy_timeout_ms)
    try:
        registry = Registry(db, chunk_size=spec.chunk_size, limits=spec.limits)
        job = JobStore(db).get(job_id)
        return run_job(registry, job, worker_id, handlers, heartbeat_s).status
    finally:
        db.dispose()


def warm_up(handlers: Mapping[str, Handler]) -> tuple[str, int]:
    """The body of a node's warm-up task: the jobs' code loaded in the Ray worker that runs
    it (the handlers' modules, torch and the trainers among them, are imported as the
    argument is unpickled), so that the first job on the node does not wait for it; the
    node's id and the worker's process id."""
    del handlers  # loading it was the work
    set_torch_threads()
    node: str = ray.get_runtime_context().get_node_id()
    return node, os.getpid()


def cpu_nodes() -> list[str]:
    """The ids of the cluster's live nodes that have CPUs."""
    return [
        str(n["NodeID"])
        for n in ray.nodes()  # type: ignore[no-untyped-call]
        if n.get("Alive") and n.get("Resources", {}).get("CPU", 0) > 0
    ]


class RayExecutor(Executor):
    """Runs jobs as Ray tasks, at most ``max_in_flight`` at a time.

    :param warm: warm each node as the executor starts and as nodes join (looked for every
        :data:`NODES_EVERY_S` seconds): a task of one CPU there loads the jobs' code into
        its Ray worker, which Ray then reuses for this executor's jobs, so that a node's
        first job does not pay the import of torch and the trainers (1.5 s and more).
    """

    kind = "ray"

    def __init__(
        self,
        registry: Registry,
        *,
        address: str | None = None,
        max_in_flight: int = 1,
        num_cpus: int = 1,
        handlers: Mapping[str, Handler] | None = None,
        timing: Timing | None = None,
        identity: ProcessIdentity | None = None,
        warm: bool = True,
    ) -> None:
        super().__init__(registry, handlers=handlers, timing=timing, identity=identity)
        self.spec = DatabaseSpec.of(registry)
        self.address = address
        self.max_in_flight = max(max_in_flight, 1)
        self.num_cpus = num_cpus
        self.warm = warm
        #: the nodes warmed (their warm-up task submitted), the worker each warm-up that
        #: finished ran in (its process id, by node), and the warm-ups not yet done
        self.warmed: set[str] = set()
        self.warm_workers: dict[str, int] = {}
        self._warming: dict[Any, tuple[str, float]] = {}
        self._owns_ray = False
        self._in_flight: dict[Any, tuple[JobInfo, str]] = {}
        self._serial = 0

    def _init_ray(self) -> None:
        if ray.is_initialized():
            return
        if self.address:
            ray.init(address=self.address, log_to_driver=False)
        else:
            ray.init(num_cpus=self.num_cpus, include_dashboard=False, log_to_driver=False)
            self._owns_ray = True
        logger.info("Ray executor connected (%s)", self.address or "local instance")

    def _start_workers(self) -> None:
        self._init_ray()
        self._spawn("ray-dispatcher", self._dispatch)

    def _submit(self, task: Any) -> bool:
        self._serial += 1
        worker_id = self.identity.worker_id(self.kind, self._serial)
        job = self.store.claim(worker_id, self.kinds)
        if job is None:
            return False
        ref = task.remote(self.spec, job.id, worker_id, self.handlers, self.timing.heartbeat_s)
        self._in_flight[ref] = (job, worker_id)
        logger.info("job %s (%s) submitted to Ray as %s", job.id, job.kind, worker_id)
        return True

    def _reap(self, refs: list[Any]) -> None:
        for ref in refs:
            job, worker_id = self._in_flight.pop(ref)
            try:
                ray.get(ref)
            except Exception as exc:  # the task died (worker crashed, killed, unpicklable...)
                reason = f"Ray task of {worker_id} failed: {describe_error(exc)}"
                lose_job(self.registry, self.handlers, job, reason)
            finally:
                self._finished(job.id)

    def _warm_nodes(self, task: Any) -> None:
        """Submit a warm-up task to each live node not warmed yet, pinned to it."""
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy  # noqa: PLC0415

        for node in cpu_nodes():
            if node in self.warmed:
                continue
            self.warmed.add(node)
            pinned = task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(node, False))
            self._warming[pinned.remote(self.handlers)] = (node, time.monotonic())

    def _warm_done(self) -> None:
        """Log the warm-ups that finished (a failed one is no job's failure)."""
        if not self._warming:
            return
        done, _ = ray.wait(list(self._warming), num_returns=len(self._warming), timeout=0)
        for ref in done:
            node, since = self._warming.pop(ref)
            try:
                _, pid = ray.get(ref)
                self.warm_workers[node] = pid
                logger.info(
                    "Ray node %s warm in %.1f s (worker %d)", node, time.monotonic() - since, pid
                )
            except Exception as exc:  # the node went, or the import failed there
                logger.warning("warming Ray node %s failed: %s", node, describe_error(exc))

    def _beat(self) -> None:
        for job, worker_id in list(self._in_flight.values()):
            self.store.heartbeat(job.id, worker_id)

    def _dispatch(self) -> None:
        task = ray.remote(num_cpus=1, max_retries=0)(run_remote)
        warming = ray.remote(num_cpus=1, max_retries=0)(warm_up)
        last_beat = time.monotonic()
        nodes_at = -NODES_EVERY_S
        while not self._stop.is_set():
            try:
                if self.warm and time.monotonic() - nodes_at >= NODES_EVERY_S:
                    nodes_at = time.monotonic()
                    self._warm_nodes(warming)
                self._warm_done()
                while len(self._in_flight) < self.max_in_flight and self._submit(task):
                    pass
                if time.monotonic() - last_beat >= self.timing.heartbeat_s:
                    self._beat()
                    last_beat = time.monotonic()
            except Exception as exc:  # keep dispatching through database hiccups
                logger.warning("Ray dispatcher: %s", describe_error(exc))
            if not self._in_flight:
                self._idle()
                continue
            ready, _ = ray.wait(
                list(self._in_flight), num_returns=1, timeout=self.timing.poll_interval
            )
            self._reap(ready)

    def stop(self, timeout: float | None = 10.0) -> None:
        """Stop dispatching; a local Ray instance is shut down and its unfinished jobs failed."""
        super().stop(timeout)
        if not self._owns_ray:
            return
        for job, worker_id in self._in_flight.values():
            self.store.fail(job.id, "worker lost: the Ray executor was stopped", worker_id)
        self._in_flight.clear()
        ray.shutdown()
        self._owns_ray = False
