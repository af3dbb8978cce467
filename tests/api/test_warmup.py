"""The server's warm-up: it runs when the app starts, before the first request, reads only, and
never stops the start (a failing or overlong warm-up is logged and the server serves anyway)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient

from skillbank.api import create_app, warmup
from skillbank.config import Settings
from skillbank.registry.compositions import CompositionStore
from skillbank.skills.bundle import save_bundle

V1 = "/api/v1"


def _sqlite(where: Path) -> str:
    """A SQLite file for the tests of the start itself (the reads run on both backends)."""
    where.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{where / 'registry.db'}"


@contextmanager
def _app(database_url: str, tmp_path: Path, **fields: Any) -> Iterator[FastAPI]:
    migrate_fresh(database_url)
    settings = Settings(database_url=database_url, temp_dir=str(tmp_path / "tmp"), **fields)
    application = create_app(settings)
    try:
        yield application
    finally:
        application.state.registry.db.dispose()


@contextmanager
def _statements(app: FastAPI) -> Iterator[list[str]]:
    """The SQL the app's database runs meanwhile (on either of its engines)."""
    seen: list[str] = []

    def note(_conn: Any, _cursor: Any, statement: str, *_rest: Any) -> None:
        seen.append(" ".join(statement.split()))

    db = app.state.registry.db
    engines = {id(e): e for e in (db.engine, db._loop_engine)}.values()
    for engine in engines:
        sa.event.listen(engine, "before_cursor_execute", note)
    try:
        yield seen
    finally:
        for engine in engines:
            sa.event.remove(engine, "before_cursor_execute", note)


def _counts(app: FastAPI) -> dict[str, int]:
    with app.state.registry.db.engine.connect() as conn:
        return {
            table: conn.execute(sa.text(f"SELECT count(*) FROM {table}")).scalar_one()
            for table in ("skills", "skill_versions", "compositions", "jobs", "validations")
        }


def test_the_warm_up_runs_at_start_and_only_reads(
    database_url: str, tmp_path: Path, bundle_factory: Any
) -> None:
    with _app(database_url, tmp_path, warm_up_seconds=30, workers=0) as app:
        path = tmp_path / "reach.zip"
        save_bundle(bundle_factory(name="reach", spec="F b"), path)
        app.state.registry.register_bundle(path)
        before = _counts(app)
        assert app.openapi_schema is None
        with _statements(app) as seen, TestClient(app) as client:
            # before any request: the routes' models and the OpenAPI document are built, and
            # the composition path's reads and the newest version's read have run
            assert app.openapi_schema is not None
            ran = list(seen)
            assert client.get(f"{V1}/healthz").status_code == 200
        writes = [s for s in ran if s.split()[0].upper() in {"INSERT", "UPDATE", "DELETE"}]
        assert writes == []
        assert any("FROM tokens" in s for s in ran), ran
        assert any("FROM jobs" in s for s in ran), ran
        assert any("FROM composition_operands" in s for s in ran), ran
        assert any("FROM composition_artifacts" in s for s in ran), ran
        assert any("FROM validations" in s for s in ran), ran
        assert any("FROM skill_versions" in s and "ORDER BY" in s for s in ran), ran
        assert _counts(app) == before


def test_a_failing_warm_up_is_logged_and_the_server_starts(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    def broken(_store: CompositionStore) -> None:
        raise RuntimeError("the warm-up broke")

    monkeypatch.setattr(CompositionStore, "warm_reads", broken)
    caplog.set_level(logging.WARNING, logger=warmup.__name__)
    with (
        _app(_sqlite(tmp_path), tmp_path, warm_up_seconds=30, workers=1) as app,
        TestClient(app) as client,
    ):
        assert client.get(f"{V1}/healthz").status_code == 200
        assert app.state.executor is not None  # the jobs' executor runs as ever
        assert client.get(f"{V1}/skills").status_code == 200
    failed = [r for r in caplog.records if "warm-up failed" in r.getMessage()]
    assert len(failed) == 1
    assert failed[0].exc_info is not None and "the warm-up broke" in str(failed[0].exc_info[1])


def test_a_warm_up_past_its_bound_goes_on_while_the_server_starts(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    release, finished = threading.Event(), threading.Event()

    def slow(app: FastAPI, *, runs_jobs: bool) -> None:
        release.wait(30)
        finished.set()

    monkeypatch.setattr(warmup, "warm_up", slow)
    caplog.set_level(logging.WARNING, logger=warmup.__name__)
    with (
        _app(_sqlite(tmp_path), tmp_path, warm_up_seconds=0.2, workers=0) as app,
        TestClient(app) as client,
    ):
        assert client.get(f"{V1}/healthz").status_code == 200
        assert not finished.is_set()  # served while the warm-up still ran
        release.set()
        assert finished.wait(10)
    assert any("more than 0.2 s" in r.getMessage() for r in caplog.records)


def test_no_warm_up_with_zero_seconds(tmp_path: Path) -> None:
    with (
        _app(_sqlite(tmp_path), tmp_path, warm_up_seconds=0, workers=0) as app,
        TestClient(app) as client,
    ):
        assert app.openapi_schema is None
        assert client.get(f"{V1}/healthz").status_code == 200


def test_only_a_server_that_runs_jobs_warms_up_its_submissions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[bool] = []
    real = warmup.warm_up

    def recorded(app: FastAPI, *, runs_jobs: bool) -> None:
        calls.append(runs_jobs)
        real(app, runs_jobs=runs_jobs)

    monkeypatch.setattr(warmup, "warm_up", recorded)
    for workers in (0, 1):
        url = _sqlite(tmp_path / str(workers))
        with _app(url, tmp_path, warm_up_seconds=30, workers=workers) as app, TestClient(app):
            assert app.openapi_schema is not None
    # without workers the server starts without torch (the submissions' module imports it)
    assert calls == [False, True]
