"""The job store: lifecycle, guarded writes, stale recovery, and claims that never collide."""

from __future__ import annotations

import dataclasses
import threading
from datetime import timedelta
from typing import Any

import pytest
import sqlalchemy as sa

from skillbank.errors import ConfigError, NotFoundError
from skillbank.registry import Database
from skillbank.registry.jobs import JobStore
from skillbank.registry.models import JobRow, utcnow


def test_a_job_goes_from_queued_to_succeeded(registry: Any) -> None:
    store = JobStore(registry.db)
    job = store.create("test.echo", {"x": 1})
    assert (job.status, job.progress, job.worker_id) == ("queued", 0.0, None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        job.status = "running"  # type: ignore[misc]
    claimed = store.claim("w1")
    assert claimed is not None and claimed.id == job.id
    assert (claimed.status, claimed.worker_id) == ("running", "w1")
    assert claimed.started_at is not None and claimed.heartbeat_at is not None
    assert store.claim("w2") is None
    assert store.heartbeat(job.id, "w1", 0.5, "half way")
    assert (store.get(job.id).progress, store.get(job.id).message) == (0.5, "half way")
    assert store.heartbeat(job.id, "w1", 7.0)  # clamped into [0, 1]
    assert store.get(job.id).progress == 1.0
    assert store.succeed(job.id, {"answer": 42}, "w1")
    done = store.get(job.id)
    assert (done.status, done.result, done.done) == ("succeeded", {"answer": 42}, True)
    assert done.finished_at is not None


def test_jobs_are_claimed_oldest_first_and_by_kind(registry: Any) -> None:
    store = JobStore(registry.db)
    first = store.create("a", {})
    second = store.create("b", {})
    third = store.create("a", {})
    claimed_b = store.claim("w", kinds=["b"])
    assert claimed_b is not None and claimed_b.id == second.id
    claimed = [store.claim("w"), store.claim("w")]
    assert [j.id for j in claimed if j is not None] == [first.id, third.id]
    assert store.count("running") == 3
    assert [j.id for j in store.list(kind="a")] == [third.id, first.id]
    with pytest.raises(ConfigError, match="unknown job status"):
        store.list(status="runing")


def test_writes_of_a_worker_that_lost_its_job_are_refused(registry: Any) -> None:
    store = JobStore(registry.db)
    job = store.create("k", {})
    store.claim("w1")
    assert not store.heartbeat(job.id, "someone-else")
    assert not store.succeed(job.id, {}, "someone-else")
    assert store.fail(job.id, "ValueError: bad", "w1")
    failed = store.get(job.id)
    assert (failed.status, failed.error) == ("failed", "ValueError: bad")
    assert not store.heartbeat(job.id, "w1")  # it is finished
    assert not store.succeed(job.id, {}, "w1")
    assert store.get(job.id).status == "failed"


def _age_heartbeat(registry: Any, job_id: str, seconds: float) -> None:
    with registry.db.session(write=True) as s:
        s.execute(
            sa.update(JobRow)
            .where(JobRow.id == job_id)
            .values(heartbeat_at=utcnow() - timedelta(seconds=seconds))
        )


def test_recovery_fails_running_jobs_with_a_stale_heartbeat_only(registry: Any) -> None:
    store = JobStore(registry.db)
    stale, fresh, queued = (store.create("k", {}) for _ in range(3))
    store.claim("dead-worker")
    store.claim("live-worker")
    _age_heartbeat(registry, stale.id, 120)
    lost = store.recover(stale_after_s=60)
    assert [j.id for j in lost] == [stale.id]
    assert lost[0].status == "failed"
    assert lost[0].error is not None and lost[0].error.startswith("worker lost:")
    assert "dead-worker" in lost[0].error
    assert store.get(fresh.id).status == "running"
    assert store.get(queued.id).status == "queued"
    # the dead worker comes back: its late result is discarded, the failure stands
    assert not store.succeed(stale.id, {"late": True}, "dead-worker")
    assert store.get(stale.id).status == "failed"


def test_unknown_job_is_not_found(registry: Any) -> None:
    with pytest.raises(NotFoundError, match="no job"):
        JobStore(registry.db).get("nope")


def test_two_workers_never_claim_the_same_job(registry: Any, database_url: str) -> None:
    """Four claimers on two separate engines (as two processes would be) drain 40 jobs."""
    jobs = {JobStore(registry.db).create("k", {"i": i}).id for i in range(40)}
    other = Database(database_url)
    stores = [JobStore(registry.db), JobStore(other)] * 2
    claims: dict[str, list[str]] = {f"w{i}": [] for i in range(len(stores))}
    start = threading.Barrier(len(stores))

    def drain(worker: str, store: JobStore) -> None:
        start.wait()
        while (job := store.claim(worker)) is not None:
            claims[worker].append(job.id)

    threads = [
        threading.Thread(target=drain, args=(w, s)) for w, s in zip(claims, stores, strict=True)
    ]
    try:
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
    finally:
        other.dispose()
    taken = [j for ids in claims.values() for j in ids]
    assert sorted(taken) == sorted(jobs)  # every job once, none twice
    owners = {j.id: j.worker_id for j in JobStore(registry.db).list(limit=100)}
    for worker, ids in claims.items():
        assert all(owners[j] == worker for j in ids)


def test_a_queued_or_running_job_is_cancelled_and_never_written_again(registry: Any) -> None:
    store = JobStore(registry.db)
    running = store.create("k", {})
    finished = store.create("k", {})
    store.claim("w1")
    store.claim("w1")
    queued = store.create("k", {})
    assert store.get(running.id).status == store.get(finished.id).status == "running"
    store.succeed(finished.id, {"done": True}, "w1")
    assert store.cancel(queued.id).status == "cancelled"
    assert store.claim("w2") is None  # a cancelled job is never claimed
    cancelled = store.cancel(running.id, "cancelled by the test")
    assert (cancelled.status, cancelled.message, cancelled.done) == (
        "cancelled",
        "cancelled by the test",
        True,
    )
    assert cancelled.finished_at is not None and cancelled.result is None
    # its worker has lost it: every write of its is refused
    assert not store.heartbeat(running.id, "w1", 0.5)
    assert not store.succeed(running.id, {}, "w1")
    assert not store.fail(running.id, "late", "w1")
    assert not store.fail(running.id, "late")  # nor failed by anyone
    assert store.cancel(finished.id).status == "succeeded"  # a finished job stays as it is
    assert store.cancel(running.id).message == "cancelled by the test"
    assert {j.id for j in store.list(status="cancelled")} == {queued.id, running.id}
    assert store.count("cancelled") == 2
    with registry.db.session(write=True) as s:  # a beat long gone: recovery leaves it alone
        s.execute(sa.update(JobRow).values(heartbeat_at=utcnow() - timedelta(hours=1)))
    assert store.recover(1.0) == ()
    assert store.get(running.id).status == "cancelled"
    with pytest.raises(NotFoundError):
        store.cancel("0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b")
