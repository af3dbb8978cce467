"""Executors: where claimed jobs run. One interface, in-process threads or a Ray cluster.

Both poll the jobs table (a wake-up after an enqueue makes them look at once), recover the
jobs of dead workers when they start and then periodically, tell their listeners
(:meth:`Executor.on_finished`) when a job of theirs has finished, and can be stopped. Jobs are only
ever taken with :meth:`JobStore.claim`, so any number of executors, in any number of
processes and machines, can share one database: ``skillbank worker`` is one more of them.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from skillbank.config import Settings
from skillbank.errors import SkillbankError
from skillbank.registry import Registry
from skillbank.registry.jobs import JobInfo, JobStore
from skillbank.workers.handlers import Handler, default_handlers
from skillbank.workers.identity import ProcessIdentity
from skillbank.workers.runner import (
    DEFAULT_HEARTBEAT_S,
    DEFAULT_STALE_AFTER_S,
    recover_jobs,
    run_job,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Timing:
    """:param poll_interval: seconds between looks at an empty queue.
    :param heartbeat_s: seconds between heartbeats of a running job.
    :param stale_after_s: a running job without a heartbeat for this long is failed.
    :param recover_every_s: seconds between recovery passes.
    """

    poll_interval: float = 1.0
    heartbeat_s: float = DEFAULT_HEARTBEAT_S
    stale_after_s: float = DEFAULT_STALE_AFTER_S
    recover_every_s: float = 30.0


class Executor(ABC):
    """Runs the jobs of a registry's database.

    :param handlers: job kinds and their handlers (default: skillbank's own).
    :param timing: polling, heartbeat and recovery periods.
    :param identity: this process (worker ids are derived from it).
    """

    kind = "executor"

    def __init__(
        self,
        registry: Registry,
        *,
        handlers: Mapping[str, Handler] | None = None,
        timing: Timing | None = None,
        identity: ProcessIdentity | None = None,
    ) -> None:
        self.registry = registry
        self.store = JobStore(registry.db)
        self.handlers: Mapping[str, Handler] = (
            default_handlers() if handlers is None else dict(handlers)
        )
        self.timing = timing or Timing()
        self.identity = identity or ProcessIdentity()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[Callable[[str], None]] = []

    @property
    def kinds(self) -> tuple[str, ...]:
        """The job kinds this executor takes."""
        return tuple(sorted(self.handlers))

    def recover(self) -> tuple[JobInfo, ...]:
        """Fail the running jobs of workers that are gone (see :func:`recover_jobs`)."""
        return recover_jobs(self.registry, self.handlers, self.identity, self.timing.stale_after_s)

    def wake(self) -> None:
        """A job was queued: look now rather than at the next poll."""
        self._wake.set()

    def on_finished(self, listener: Callable[[str], None]) -> None:
        """Call ``listener(job_id)`` (in the executor's thread) each time a job this executor
        ran has finished, succeeded or failed, its outcome stored."""
        self._listeners.append(listener)

    def _finished(self, job_id: str) -> None:
        for listener in self._listeners:
            try:
                listener(job_id)
            except Exception:  # a listener's failure is not the job's
                logger.exception("listener of finished job %s raised", job_id)

    def _idle(self) -> None:
        self._wake.wait(self.timing.poll_interval)
        self._wake.clear()

    def _spawn(self, name: str, target: Callable[[], None]) -> None:
        thread = threading.Thread(target=target, name=name, daemon=True)
        thread.start()
        self._threads.append(thread)

    def _supervise(self) -> None:
        while not self._stop.wait(self.timing.recover_every_s):
            try:
                self.recover()
            except SkillbankError as exc:
                logger.warning("job recovery failed: %s", exc)

    def start(self) -> None:
        """Recover what the previous run of this process left, then start working."""
        self._stop.clear()
        lost = self.recover()
        if lost:
            logger.warning("failed %d job(s) of workers that are gone", len(lost))
        self._start_workers()
        self._spawn(f"{self.kind}-recovery", self._supervise)

    @abstractmethod
    def _start_workers(self) -> None: ...

    def stop(self, timeout: float | None = 10.0) -> None:
        """Stop taking jobs; wait up to ``timeout`` s for the threads (jobs may run on)."""
        self._stop.set()
        self._wake.set()
        deadline = None if timeout is None else time.monotonic() + timeout
        for thread in self._threads:
            left = None if deadline is None else max(deadline - time.monotonic(), 0.0)
            thread.join(left)
        self._threads = [t for t in self._threads if t.is_alive()]

    def __enter__(self) -> Executor:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class LocalExecutor(Executor):
    """``workers`` threads of this process, each claiming and running one job at a time."""

    kind = "local"

    def __init__(
        self,
        registry: Registry,
        *,
        workers: int = 1,
        handlers: Mapping[str, Handler] | None = None,
        timing: Timing | None = None,
        identity: ProcessIdentity | None = None,
    ) -> None:
        super().__init__(registry, handlers=handlers, timing=timing, identity=identity)
        self.workers = workers

    def run_once(self, slot: int | str = "once") -> JobInfo | None:
        """Claim one job and run it in the calling thread; the finished job, or None."""
        worker_id = self.identity.worker_id(self.kind, slot)
        job = self.store.claim(worker_id, self.kinds)
        if job is None:
            return None
        try:
            return run_job(self.registry, job, worker_id, self.handlers, self.timing.heartbeat_s)
        finally:
            self._finished(job.id)

    def drain(self) -> int:
        """Run jobs in the calling thread until none is queued; how many ran."""
        count = 0
        while self.run_once() is not None:
            count += 1
        return count

    def _work(self, slot: int) -> None:
        while not self._stop.is_set():
            try:
                ran = self.run_once(slot)
            except SkillbankError as exc:  # database unreachable: back off, keep the thread
                logger.warning("worker %s: %s", slot, exc)
                ran = None
            if ran is None:
                self._idle()

    def _start_workers(self) -> None:
        for slot in range(self.workers):
            self._spawn(f"local-worker-{slot}", functools.partial(self._work, slot))


def make_executor(
    settings: Settings, registry: Registry, handlers: Mapping[str, Handler] | None = None
) -> Executor:
    """The executor ``settings.executor`` names: ``local`` (``settings.workers`` threads) or
    ``ray`` (at most ``settings.workers`` jobs in flight, at least one)."""
    if settings.executor == "ray":
        # Ray is an optional extra, imported when settings ask for it
        from skillbank.workers.ray_executor import RayExecutor  # noqa: PLC0415

        return RayExecutor(
            registry,
            address=settings.ray_address,
            max_in_flight=max(settings.workers, 1),
            handlers=handlers,
        )
    return LocalExecutor(registry, workers=settings.workers, handlers=handlers)
