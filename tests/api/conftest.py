"""API fixtures: an app on a fresh database, tokens per scope, a live uvicorn server."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn
from backends import migrate_fresh
from fastapi import FastAPI
from fastapi.testclient import TestClient
from hostile import error_shape

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens

MAX_UPLOAD = 8 * 1024 * 1024


@pytest.fixture
def api_settings(database_url: str, tmp_path: Path) -> Settings:
    """Settings on the test database, with a small upload limit and chunk size."""
    return Settings(
        database_url=database_url,
        max_upload_bytes=MAX_UPLOAD,
        chunk_size=64 * 1024,
        temp_dir=str(tmp_path / "registry-tmp"),
    )


@pytest.fixture
def app(api_settings: Settings) -> Iterator[FastAPI]:
    """The app on a database at head (PostgreSQL must be: `serve` refuses an old schema there;
    the SQLite file is a copy of one migrated once, which `serve` would bring to head too)."""
    migrate_fresh(api_settings.database_url)
    application = create_app(api_settings)
    yield application
    application.state.registry.db.dispose()


@pytest.fixture
def client(app: FastAPI) -> Iterator[TestClient]:
    """A TestClient of the app."""
    with TestClient(app) as test_client:
        yield test_client


@pytest.fixture
def secrets(app: FastAPI) -> dict[str, str]:
    """One token secret per scope."""
    db = app.state.registry.db
    return {
        scope: tokens.create_token(db, [scope], f"{scope}-token")[0]
        for scope in ("read", "write", "admin")
    }


@pytest.fixture
def auth(secrets: dict[str, str]) -> dict[str, dict[str, str]]:
    """Authorization headers per scope."""
    return {scope: {"Authorization": f"Bearer {s}"} for scope, s in secrets.items()}


def free_socket() -> socket.socket:
    """A listening-ready socket bound to a free loopback port."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    return sock


@pytest.fixture
def live_server(app: FastAPI) -> Iterator[str]:
    """The app served by a real uvicorn on 127.0.0.1 (in a thread); its base URL."""
    sock = free_socket()
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=20)
        sock.close()


@pytest.fixture
def error_of() -> Callable[[Any], dict[str, Any]]:
    """Checks an answer has the error shape; returns its error object."""
    return error_shape
