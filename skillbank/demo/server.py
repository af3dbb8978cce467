"""A registry served on loopback for the demo: uvicorn in a thread, its workers in-process."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import uvicorn

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.errors import SkillbankError
from skillbank.registry import Registry, tokens


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@contextmanager
def serve(database_url: str) -> Iterator[tuple[str, str]]:
    """Serve a registry on ``database_url``; yields its base URL and a write token."""
    settings = Settings(database_url=database_url, workers=1)
    registry = Registry.from_settings(settings)
    app = create_app(settings, registry)
    secret, _ = tokens.create_token(registry.db, ["read", "write"], "demo")
    port = _free_port()
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, name="skillbank-demo-server", daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise SkillbankError("the demo server did not start")
        time.sleep(0.05)
    try:
        yield url, secret
    finally:
        server.should_exit = True
        thread.join(timeout=30)
        registry.db.dispose()
