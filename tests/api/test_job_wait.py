"""``GET /jobs/{id}?wait=S``: the answer comes once the job has finished (the app's executor
says so at once, other processes' jobs are read again), or with its state once the wait is over;
the client's ``wait_job`` waits on the server."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import waiting
from skillbank.api.waiting import MAX_JOB_WAIT_S, JobEvents
from skillbank.client import Client
from skillbank.registry.jobs import JobStore
from skillbank.workers import Handler, JobContext, LocalExecutor, Timing

FAST = Timing(poll_interval=0.05, heartbeat_s=0.05, stale_after_s=60.0, recover_every_s=0.2)


class Gate:
    """A job handler that runs until the test opens the gate."""

    def __init__(self) -> None:
        self.started = threading.Event()
        self.open = threading.Event()

    def run(self, ctx: JobContext) -> dict[str, Any]:
        self.started.set()
        assert self.open.wait(60), "the test never opened the gate"
        return {"through": True}


@pytest.fixture
def gate() -> Gate:
    return Gate()


@pytest.fixture
def gated(app: FastAPI, gate: Gate) -> Iterator[TestClient]:
    """The app with an executor of its own that runs ``test.gate`` jobs."""
    executor = LocalExecutor(
        app.state.registry, handlers={"test.gate": Handler(gate.run)}, timing=FAST
    )
    app.state.executor = executor
    executor.start()
    try:
        with TestClient(app) as test_client:
            yield test_client
    finally:
        executor.stop()
        app.state.executor = None


def _until(condition: Callable[[], bool], timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "the request never started waiting"
        time.sleep(0.01)


def _get_in_thread(client: TestClient, url: str, headers: dict[str, str]) -> Any:
    answer: dict[str, Any] = {}

    def get() -> None:
        answer["response"] = client.get(url, headers=headers)

    thread = threading.Thread(target=get)
    thread.start()
    return thread, answer


def test_a_wait_answers_as_soon_as_the_apps_executor_has_finished_the_job(
    app: FastAPI,
    gated: TestClient,
    gate: Gate,
    auth: dict[str, dict[str, str]],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # no reading again while waiting: only the executor's word can end the wait early
    monkeypatch.setattr(waiting, "RECHECK_S", 3600.0)
    first_read = threading.Event()
    read = waiting.run_in_threadpool

    async def noted_read(func: Any, *args: Any) -> Any:
        found = await read(func, *args)
        first_read.set()
        return found

    monkeypatch.setattr(waiting, "run_in_threadpool", noted_read)
    store = JobStore(app.state.registry.db)
    job = store.create("test.gate", {})
    executor = app.state.executor
    executor.wake()
    assert gate.started.wait(30)
    thread, answer = _get_in_thread(gated, f"/api/v1/jobs/{job.id}?wait=30", auth["read"])
    assert first_read.wait(30)  # the request has read the job running, and waits
    gate.open.set()
    thread.join(timeout=25)  # well before the wait of 30 s would be over
    assert not thread.is_alive(), "the wait did not end when the job finished"
    response = answer["response"]
    assert response.status_code == 200
    assert response.json()["status"] == "succeeded"
    assert response.json()["result"] == {"through": True}


def test_a_wait_sees_a_job_that_another_process_finished(
    app: FastAPI, client: TestClient, auth: dict[str, dict[str, str]]
) -> None:
    store = JobStore(app.state.registry.db)
    job = store.create("test.elsewhere", {})  # a kind this app's executor does not take
    thread, answer = _get_in_thread(client, f"/api/v1/jobs/{job.id}?wait=30", auth["read"])
    _until(lambda: app.state.job_events.waiting(job.id) == 1)
    assert store.fail(job.id, "done elsewhere")  # as a `skillbank worker` process would
    thread.join(timeout=25)
    assert not thread.is_alive()
    assert answer["response"].json()["status"] == "failed"
    assert answer["response"].json()["error"] == "done elsewhere"


def test_a_wait_for_a_job_nobody_runs_answers_with_its_state_once_over(
    app: FastAPI, client: TestClient, auth: dict[str, dict[str, str]]
) -> None:
    job = JobStore(app.state.registry.db).create("test.nobody", {})
    response = client.get(f"/api/v1/jobs/{job.id}", params={"wait": 0.2}, headers=auth["read"])
    assert response.status_code == 200
    assert response.json()["status"] == "queued"


@pytest.mark.parametrize("wait", [-1, MAX_JOB_WAIT_S + 1, "soon"])
def test_a_wait_out_of_bounds_is_refused(
    app: FastAPI, client: TestClient, auth: dict[str, dict[str, str]], wait: Any
) -> None:
    job = JobStore(app.state.registry.db).create("test.nobody", {})
    response = client.get(f"/api/v1/jobs/{job.id}", params={"wait": wait}, headers=auth["read"])
    assert response.status_code == 422


def test_a_wait_for_an_unknown_job_is_a_404(
    client: TestClient, auth: dict[str, dict[str, str]]
) -> None:
    unknown = "00000000-0000-4000-8000-000000000000"
    response = client.get(f"/api/v1/jobs/{unknown}", params={"wait": 5}, headers=auth["read"])
    assert response.status_code == 404


def test_job_events_wake_the_waiters_of_that_job_only_and_all_at_shutdown() -> None:
    events = JobEvents()

    async def scenario() -> tuple[bool, bool, bool, bool]:
        with events.watch("a") as a, events.watch("b") as b:
            threading.Thread(target=events.finished, args=("a",)).start()
            await asyncio.wait_for(a.wait(), timeout=30)
            await asyncio.sleep(0)
            b_after_a = b.is_set()
            events.close()
            await asyncio.wait_for(b.wait(), timeout=30)
        with events.watch("c") as c:  # after the shutdown a wait ends at once
            c_at_once = c.is_set()
        return a.is_set(), b_after_a, b.is_set(), c_at_once

    assert asyncio.run(scenario()) == (True, False, True, True)
    assert events.closed


def test_wait_job_waits_on_the_server_within_its_bound(
    app: FastAPI, client: TestClient, auth: dict[str, dict[str, str]]
) -> None:
    store = JobStore(app.state.registry.db)
    job = store.create("test.elsewhere", {})
    asked: list[httpx.Request] = []

    def forward(request: httpx.Request) -> httpx.Response:
        asked.append(request)
        if len(asked) == 2:
            store.fail(job.id, "second look")
        response = client.request(request.method, str(request.url), headers=dict(request.headers))
        return httpx.Response(response.status_code, content=response.content)

    token = auth["read"]["Authorization"].removeprefix("Bearer ")
    with Client("http://testserver", token=token, transport=httpx.MockTransport(forward)) as api:
        done = api.wait_job(job.id, poll=0.05, timeout=60)
        assert done.status == "failed"
        api.get_job(job.id, wait=10 * MAX_JOB_WAIT_S)
    waits = [float(r.url.params["wait"]) for r in asked]
    assert len(waits) >= 2 and all(0 < w <= 0.05 for w in waits[:-1])
    assert waits[-1] == MAX_JOB_WAIT_S  # a longer wait is asked as the server's bound
