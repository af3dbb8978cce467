"""The client waits a little for a registry that is still starting, and no longer."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn

from skillbank.api import create_app
from skillbank.client import Client
from skillbank.config import Settings


def test_a_registry_that_starts_late_is_waited_for(tmp_path: Path) -> None:
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'late.db'}"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))  # bound, not listening: connections are refused
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    starter = threading.Timer(0.8, server.run, kwargs={"sockets": [sock]})
    starter.start()
    try:
        started = time.monotonic()
        with Client(f"http://127.0.0.1:{port}", connect_wait=20) as client:
            assert client.health().status == "ok"
        assert time.monotonic() - started >= 0.8  # it really waited for the server
    finally:
        server.should_exit = True
        starter.join(timeout=20)
        sock.close()
        app.state.registry.db.dispose()


def test_nothing_listening_fails_after_the_wait() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with Client(f"http://127.0.0.1:{port}", connect_wait=0.5) as client:
            started = time.monotonic()
            with pytest.raises(httpx.ConnectError):
                client.health()
            assert 0.3 <= time.monotonic() - started < 5
