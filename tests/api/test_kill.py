"""A registration killed with SIGKILL leaves nothing half-registered (and its temporary file
is removed at the next start); the next one works."""

from __future__ import annotations

import hashlib
import json
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from serving import Server, cli, server_env

from skillbank.skills.bundle import save_bundle

pytestmark = pytest.mark.e2e  # processes killed mid-upload (make test-e2e)

BOUNDARY = "killtestboundary"


@pytest.fixture
def server(database_url: str, tmp_path: Path) -> Iterator[tuple[Server, str]]:
    env = server_env(database_url, chunk_size=256 * 1024, temp_dir=tmp_path / "registry-tmp")
    cli(env, "db", "upgrade")
    token = json.loads(cli(env, "token", "create", "--scope", "write", "--json"))["token"]
    srv = Server(env)
    srv.start()
    try:
        yield srv, token
    finally:
        srv.stop()


def _multipart(path: Path) -> bytes:
    head = (
        f'--{BOUNDARY}\r\nContent-Disposition: form-data; name="bundle"; filename="b.zip"\r\n\r\n'
    )
    return head.encode() + path.read_bytes() + f"\r\n--{BOUNDARY}--\r\n".encode()


def _send(port: int, token: str, body: bytes, upto: int) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", port))
    head = (
        "POST /api/v1/skills HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        f"Authorization: Bearer {token}\r\n"
        f"Content-Type: multipart/form-data; boundary={BOUNDARY}\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    )
    sock.sendall(head.encode() + body[:upto])
    return sock


def _register(url: str, token: str, path: Path) -> dict[str, Any]:
    with open(path, "rb") as fh:
        answer = httpx.post(
            f"{url}/api/v1/skills",
            files={"bundle": fh},
            headers={"Authorization": f"Bearer {token}"},
            timeout=120,
        )
    assert answer.status_code == 201, answer.text
    return dict(answer.json())


@pytest.mark.slow
def test_kill_mid_upload_leaves_nothing(
    server: tuple[Server, str], bundle_factory: Any, tmp_path: Path
) -> None:
    srv, token = server
    path = tmp_path / "b.zip"
    save_bundle(bundle_factory(replay_scale=20_000), path)
    body = _multipart(path)
    sock = _send(srv.port, token, body, len(body) // 2)
    time.sleep(0.5)  # the server is now blocked reading the rest of the body
    srv.kill()
    sock.close()
    scratch = Path(srv.env["SKILLBANK_TEMP_DIR"])
    [left] = scratch.iterdir()  # the upload's temporary file, which nobody removed
    assert left.stat().st_size > 0
    srv.start()
    assert list(scratch.iterdir()) == []  # removed at start-up
    assert httpx.get(f"{srv.url}/api/v1/skills").json() == {"data": [], "count": 0}
    assert httpx.get(f"{srv.url}/api/v1/skills/reach_b").status_code == 404
    version = _register(srv.url, token, path)
    assert version["version"] == 1


@pytest.mark.slow
def test_kill_after_upload_is_all_or_nothing(
    server: tuple[Server, str], bundle_factory: Any, tmp_path: Path
) -> None:
    srv, token = server
    path = tmp_path / "b.zip"
    digest = save_bundle(bundle_factory(replay_scale=40_000), path)
    body = _multipart(path)
    sock = _send(srv.port, token, body, len(body))
    time.sleep(0.3)  # while the bundle is verified and its blobs written
    srv.kill()
    sock.close()
    srv.start()
    listing = httpx.get(f"{srv.url}/api/v1/skills").json()
    assert listing["count"] in (0, 1)
    if listing["count"] == 1:  # the registration had committed: it must be complete
        served = httpx.get(f"{srv.url}/api/v1/skills/reach_b/versions/1/bundle", timeout=60).content
        assert hashlib.sha256(served).hexdigest() == digest
    version = _register(srv.url, token, path)
    assert version["version"] == listing["count"] + 1
    srv.stop()
    report = json.loads(cli(srv.env, "db", "gc", "--grace-seconds", "0", "--json"))
    assert report["blobs_removed"] >= 0
    srv.start()
    served = httpx.get(
        f"{srv.url}/api/v1/skills/reach_b/versions/latest/bundle", timeout=60
    ).content
    assert hashlib.sha256(served).hexdigest() == digest
