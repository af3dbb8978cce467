"""Executors and the job runner with test-only job kinds: results, failures, lost workers."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from skillbank.registry.jobs import JobInfo, JobStore
from skillbank.workers import (
    Handler,
    JobContext,
    LocalExecutor,
    ProcessIdentity,
    Timing,
    recover_jobs,
    run_job,
)

FAST = Timing(poll_interval=0.05, heartbeat_s=0.05, stale_after_s=60.0, recover_every_s=0.2)


def _echo(ctx: JobContext) -> dict[str, Any]:
    ctx.progress(0.5, "echoing")
    return {"echo": dict(ctx.job.payload)}


def _explode(ctx: JobContext) -> dict[str, Any]:
    raise ValueError("the handler broke on purpose")


class Recorder:
    """An on_failure hook that remembers what it was told."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, str]] = []

    def __call__(self, _registry: Any, job: JobInfo, error: str) -> None:
        self.calls.append((job.id, error))


def _wait_done(store: JobStore, job_id: str, timeout: float = 30.0) -> JobInfo:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = store.get(job_id)
        if job.done:
            return job
        time.sleep(0.02)
    raise AssertionError(f"job {job_id} still {store.get(job_id).status}")


def test_local_executor_runs_jobs_and_records_failures(registry: Any) -> None:
    recorder = Recorder()
    handlers = {"test.echo": Handler(_echo), "test.explode": Handler(_explode, recorder)}
    store = JobStore(registry.db)
    with LocalExecutor(registry, workers=2, handlers=handlers, timing=FAST) as executor:
        ok = store.create("test.echo", {"n": 3})
        bad = store.create("test.explode", {})
        executor.wake()
        ok_done, bad_done = _wait_done(store, ok.id), _wait_done(store, bad.id)
    assert (ok_done.status, ok_done.result) == ("succeeded", {"echo": {"n": 3}})
    assert ok_done.progress == 1.0 and ok_done.worker_id is not None
    assert ok_done.worker_id.startswith("local@")
    assert bad_done.status == "failed"
    assert bad_done.error == "ValueError: the handler broke on purpose"
    assert recorder.calls == [(bad.id, bad_done.error)]


def test_a_kind_without_handler_is_left_queued_by_executors_and_failed_by_run_job(
    registry: Any,
) -> None:
    store = JobStore(registry.db)
    job = store.create("test.unknown", {})
    executor = LocalExecutor(registry, handlers={"test.echo": Handler(_echo)}, timing=FAST)
    assert executor.run_once() is None  # it only claims kinds it can run
    claimed = store.claim("w")
    assert claimed is not None
    done = run_job(registry, claimed, "w", {"test.echo": Handler(_echo)})
    assert done.status == "failed"
    assert done.error is not None and "no handler for job kind 'test.unknown'" in done.error
    assert store.get(job.id).status == "failed"


def test_heartbeats_continue_while_a_handler_computes_silently(registry: Any) -> None:
    store = JobStore(registry.db)
    beats: list[Any] = []

    def quiet(ctx: JobContext) -> dict[str, Any]:
        for _ in range(3):
            time.sleep(0.15)
            beats.append(store.get(ctx.job.id).heartbeat_at)
        return {}

    store.create("test.quiet", {})
    executor = LocalExecutor(registry, handlers={"test.quiet": Handler(quiet)}, timing=FAST)
    job = executor.run_once()
    assert job is not None and job.status == "succeeded"
    assert beats[0] < beats[-1]  # the beat thread moved it without any progress call


def test_a_handler_whose_job_was_recovered_stops_and_leaves_the_failure(registry: Any) -> None:
    store = JobStore(registry.db)
    taken = threading.Event()

    def long_job(ctx: JobContext) -> dict[str, Any]:
        taken.wait(10)
        for _ in range(200):
            ctx.progress(0.1, "still here")
            time.sleep(0.01)
        return {"finished": True}

    job = store.create("test.long", {})
    executor = LocalExecutor(registry, handlers={"test.long": Handler(long_job)}, timing=FAST)
    runner = threading.Thread(target=executor.run_once)
    runner.start()
    while store.get(job.id).status != "running":
        time.sleep(0.01)
    assert store.mark_lost(store.get(job.id), "declared dead by the test")
    taken.set()
    runner.join(timeout=30)
    final = store.get(job.id)
    assert final.status == "failed"
    assert final.error == "worker lost: declared dead by the test"
    assert final.result is None


_DYING_WORKER = """
import os, sys
from skillbank.registry import Database, Registry
from skillbank.workers import Handler, LocalExecutor

def die(ctx):
    ctx.progress(0.3, "about to die")
    os._exit(3)

registry = Registry(Database(sys.argv[1]))
LocalExecutor(registry, handlers={"test.die": Handler(die)}).run_once()
"""


def test_a_job_whose_worker_process_dies_is_failed_by_recovery(
    registry: Any, database_url: str, tmp_path: Path
) -> None:
    store = JobStore(registry.db)
    recorder = Recorder()
    job = store.create("test.die", {})
    script = tmp_path / "dying_worker.py"
    script.write_text(_DYING_WORKER)
    proc = subprocess.run(
        [sys.executable, str(script), database_url], capture_output=True, timeout=120
    )
    assert proc.returncode == 3, proc.stderr.decode()
    orphan = store.get(job.id)
    assert (orphan.status, orphan.progress, orphan.message) == ("running", 0.3, "about to die")
    # another process on this host sees at once that the worker's process is gone
    lost = recover_jobs(registry, {"test.die": Handler(_echo, recorder)}, ProcessIdentity())
    assert [j.id for j in lost] == [job.id]
    failed = store.get(job.id)
    assert failed.status == "failed"
    assert failed.error is not None and failed.error.startswith("worker lost: process ")
    assert recorder.calls == [(job.id, failed.error)]


def test_a_restarted_server_fails_the_jobs_its_predecessor_was_running(registry: Any) -> None:
    """Same host and pid (a container's pid 1), another process token: a restart."""
    store = JobStore(registry.db)
    before = ProcessIdentity(token="0badc0de")
    after = ProcessIdentity(token="0ddba11")
    mine = store.create("test.echo", {})
    store.claim(before.worker_id("local", 0))
    elsewhere = store.create("test.echo", {})
    store.claim(f"local@another-host:{os.getpid()}:1234abcd/0")
    executor = LocalExecutor(
        registry, handlers={"test.echo": Handler(_echo)}, timing=FAST, identity=after
    )
    executor.start()
    try:
        assert store.get(mine.id).status == "failed"
        assert "earlier process" in (store.get(mine.id).error or "")
        # a worker on another host is judged by its heartbeat only, and it is fresh
        assert store.get(elsewhere.id).status == "running"
    finally:
        executor.stop()
    assert not any(t.is_alive() for t in executor._threads)


def test_many_local_workers_run_each_job_once(registry: Any) -> None:
    runs: list[str] = []
    lock = threading.Lock()

    def count(ctx: JobContext) -> dict[str, Any]:
        with lock:
            runs.append(ctx.job.id)
        return {}

    store = JobStore(registry.db)
    ids = [store.create("test.count", {}).id for _ in range(12)]
    handlers = {"test.count": Handler(count)}
    with LocalExecutor(registry, workers=3, handlers=handlers, timing=FAST) as executor:
        executor.wake()
        for job_id in ids:
            _wait_done(store, job_id)
    assert sorted(runs) == sorted(ids)


def test_the_executor_tells_its_listeners_of_each_finished_job(registry: Any) -> None:
    store = JobStore(registry.db)
    handlers = {"test.echo": Handler(_echo), "test.explode": Handler(_explode)}
    executor = LocalExecutor(registry, handlers=handlers, timing=FAST)
    told: list[tuple[str, str]] = []
    executor.on_finished(lambda job_id: told.append((job_id, store.get(job_id).status)))
    executor.on_finished(lambda job_id: 1 / 0)  # a broken listener is logged, nothing more
    ok = store.create("test.echo", {"n": 1})
    bad = store.create("test.explode", {})
    assert executor.drain() == 2
    # each is told once its outcome is stored
    assert told == [(ok.id, "succeeded"), (bad.id, "failed")]


def test_progress_is_written_at_most_so_often_and_the_latest_by_the_next_beat(
    registry: Any, monkeypatch: Any
) -> None:
    from skillbank.workers import handlers

    monkeypatch.setattr(handlers, "PROGRESS_EVERY_S", 3600.0)
    store = JobStore(registry.db)

    def reports(ctx: JobContext) -> dict[str, Any]:
        seen = []
        ctx.progress(0.2, "first")
        seen.append(store.get(ctx.job.id).message)
        ctx.progress(0.4, "second")  # within the interval: kept, not written
        seen.append(store.get(ctx.job.id).message)
        beat = ctx.beat()
        job = store.get(ctx.job.id)
        seen.append(job.message)
        return {"seen": seen, "beat": beat, "progress": job.progress}

    job = store.create("test.reports", {})
    slow_beat = Timing(poll_interval=0.05, heartbeat_s=3600.0)  # no beat but the handler's
    executor = LocalExecutor(
        registry, handlers={"test.reports": Handler(reports)}, timing=slow_beat
    )
    done = executor.run_once()
    assert done is not None and done.id == job.id and done.status == "succeeded"
    assert done.result == {"seen": ["first", "first", "second"], "beat": True, "progress": 0.4}


def test_a_report_kept_back_is_never_written_after_a_later_one(
    registry: Any, monkeypatch: Any
) -> None:
    # the heartbeat thread writes a kept-back report while the job's thread reports anew:
    # the writes take turns, so the later report is the one the job ends up showing
    from skillbank.workers import handlers

    monkeypatch.setattr(handlers, "PROGRESS_EVERY_S", 0.05)
    store = JobStore(registry.db)
    job = store.create("test.race", {})
    claimed = store.claim("w", ("test.race",))
    assert claimed is not None and claimed.id == job.id
    ctx = JobContext(registry, claimed, "w")
    ctx.progress(0.1, "first")
    ctx.progress(0.2, "kept back")  # within the interval
    entered, release = threading.Event(), threading.Event()
    written: list[str | None] = []
    heartbeat = JobStore.heartbeat

    def slow(
        self: JobStore, job_id: str, worker: str, fraction: Any = None, message: Any = None
    ) -> bool:
        if message == "kept back":
            entered.set()
            release.wait(5)
        done = heartbeat(self, job_id, worker, fraction, message)
        written.append(message)
        return done

    monkeypatch.setattr(JobStore, "heartbeat", slow)
    beat = threading.Thread(target=ctx.beat)
    beat.start()
    assert entered.wait(5)
    time.sleep(0.1)  # past the interval: the next report is written at once
    later = threading.Thread(target=ctx.progress, args=(0.3, "later"))
    later.start()
    later.join(0.3)  # it waits for the heartbeat's write (without the turns it would not)
    release.set()
    beat.join(5)
    later.join(5)
    assert written == ["kept back", "later"]
    assert store.get(job.id).message == "later"
