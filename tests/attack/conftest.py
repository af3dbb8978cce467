"""A real ``skillbank serve`` per backend (SQLite, PostgreSQL) for the attack suite.

On SQLite the server runs once with each HTTP parser (httptools, h11: ``SKILLBANK_HTTP_PARSER``)
when httptools is installed, so that both protocols meet every attack; on PostgreSQL with the
default one.

The server runs in a subprocess on a free loopback port, on a database of its own: a SQLite
file in a temporary directory (which ``serve`` migrates), or a PostgreSQL database created for
the run (migrated with ``skillbank db upgrade``) and dropped afterwards. A write token is made with
``skillbank token create --scope write --quiet``. The server's limits are small so that
attacks beyond them stay cheap: 1 MiB for JSON bodies (the default), 8 MiB for uploads.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from attack_server import MAX_UPLOAD, Target
from backends import (
    POSTGRES_URL,
    create_pg_database,
    drop_pg_database,
    fresh_database_name,
    postgres_available,
)
from serving import Server, cli, cli_in_background, server_env

from skillbank.api.protocol import httptools_available
from skillbank.registry import Database

_PARSERS = ["httptools", "h11"] if httptools_available() else ["h11"]


@pytest.fixture(
    scope="module",
    params=[
        *(f"sqlite-{parser}" for parser in _PARSERS),
        pytest.param("postgres", marks=pytest.mark.postgres),
    ],
)
def target(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Target]:
    """The server, started once per backend (and parser) for the module."""
    backend, _, parser = request.param.partition("-")
    tmp = tmp_path_factory.mktemp(f"attack-{request.param}")
    pg_name = None
    if backend == "sqlite":
        url = f"sqlite:///{tmp / 'registry.db'}"
    else:
        if not postgres_available():
            if os.environ.get("SKILLBANK_REQUIRE_POSTGRES"):
                pytest.fail(f"PostgreSQL not reachable at {POSTGRES_URL} (required in CI)")
            pytest.skip(f"PostgreSQL not reachable at {POSTGRES_URL}")
        pg_name = fresh_database_name("attack")
        url = create_pg_database(pg_name)
    env = server_env(
        url,
        max_upload_bytes=MAX_UPLOAD,
        temp_dir=tmp / "registry-tmp",
        http_parser=parser or "auto",
    )
    server = Server(env)
    db: Database | None = None
    try:
        create_token = ["token", "create", "--scope", "write", "--quiet"]
        if pg_name is not None:
            cli(env, "db", "upgrade")  # serve migrates SQLite itself, never PostgreSQL
            with cli_in_background(env, *create_token) as pending:  # while the server starts
                server.start()
            token = pending.result().strip()
        else:
            server.start()
            token = cli(env, *create_token).strip()
        db = Database(url)
        yield Target(server, token, db, tmp / "registry-tmp", backend)
    finally:
        server.stop()
        if db is not None:
            db.dispose()
        if pg_name is not None:
            drop_pg_database(pg_name)


@pytest.fixture
def registered(target: Target, bundle_factory: Any, tmp_path: Path) -> Target:
    """The target with ``reach_b`` v1 registered (once per server)."""
    if httpx.get(f"{target.url}/api/v1/skills/reach_b", timeout=10).status_code == 404:
        from skillbank.skills.bundle import save_bundle

        path = tmp_path / "reach_b.zip"
        save_bundle(bundle_factory(), path)
        with open(path, "rb") as fh:
            answer = httpx.post(
                f"{target.url}/api/v1/skills",
                files={"bundle": fh},
                headers=target.write,
                timeout=60,
            )
        assert answer.status_code == 201, answer.text
    return target
