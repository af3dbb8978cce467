"""Several server processes: jobs claimed exactly once, and a server that leaves nothing behind.

On SQLite and PostgreSQL: claimers in separate processes race for one set of queued jobs and
every job is taken by exactly one of them; ``skillbank serve --workers 2`` composes a batch
through both of its processes and, killed with ``kill -9``, takes its processes with it.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import pytest

from skillbank.registry import Database, migrate
from skillbank.registry.jobs import JobStore
from skillbank.skills.bundle import SkillBundle, save_bundle

pytestmark = pytest.mark.e2e  # servers on several processes (make test-e2e)

CLAIMER = """
import sys, time
from skillbank.registry import Database
from skillbank.registry.jobs import JobStore
store = JobStore(Database(sys.argv[1]))
taken = []
while True:
    job = store.claim(sys.argv[2])
    if job is None:
        break
    taken.append(job.id)
print(" ".join(taken))
"""


def test_claimers_in_separate_processes_take_each_job_once(database_url: str) -> None:
    db = Database(database_url)
    migrate.upgrade(db)
    try:
        with db.session(write=True) as s:
            ids = {JobStore.add(s, "noop", {"i": i}).id for i in range(60)}
        claimers = [
            subprocess.Popen(
                [sys.executable, "-c", CLAIMER, database_url, f"claimer-{k}"],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            for k in range(4)
        ]
        taken: list[str] = []
        by: dict[str, str] = {}
        for k, p in enumerate(claimers):
            out, err = p.communicate(timeout=180)
            assert p.returncode == 0, err
            taken += out.split()
            by.update((job_id, f"claimer-{k}") for job_id in out.split())
        assert sorted(taken) == sorted(ids)  # every job once: none missed, none twice
        # and the database agrees on who took each
        rows = {j.id: j for j in JobStore(db).list(limit=100)}
        assert {i: (rows[i].status, rows[i].worker_id) for i in ids} == {
            i: ("running", by[i]) for i in ids
        }
    finally:
        db.dispose()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve_two(port: int, env: dict[str, str], cwd: Path) -> subprocess.Popen[bytes]:
    """``skillbank serve --workers 2`` on ``port``, started (not yet answering)."""
    command = [sys.executable, "-m", "skillbank", "serve", "--workers", "2", "--port", str(port)]
    return subprocess.Popen(
        [*command, "--log-level", "warning"],
        env=env,
        cwd=cwd,
    )


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                status = (entry / "status").read_text()
            except OSError:
                continue
            ppid = next(x for x in status.splitlines() if x.startswith("PPid:")).split()[1]
            if int(ppid) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in state


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.timeout(600)
def test_serve_on_two_processes_composes_and_dies_whole(
    database_url: str, tmp_path: Path, grid_bundles: dict[str, SkillBundle]
) -> None:
    grid_bundle_files = {}
    for name in ("phi1", "phi2"):
        grid_bundle_files[name] = tmp_path / f"{name}.zip"
        save_bundle(grid_bundles[name], grid_bundle_files[name])
    if not database_url.startswith("sqlite"):
        db = Database(database_url)
        migrate.upgrade(db)
        db.dispose()
    port = _free_port()
    env = {**os.environ, "SKILLBANK_DATABASE_URL": database_url, "SKILLBANK_WORKERS": "2"}
    token = subprocess.run(
        [sys.executable, "-m", "skillbank", "token", "create", "--scope", "write", "--quiet"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    ).stdout.strip()
    server = _serve_two(port, env, tmp_path)
    base = f"http://127.0.0.1:{port}/api/v1"
    headers = {"Authorization": f"Bearer {token}"}
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                if httpx.get(f"{base}/healthz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert server.poll() is None and time.monotonic() < deadline, "server did not start"
            time.sleep(0.2)
        with httpx.Client(base_url=base, headers=headers, timeout=60) as client:
            for path in grid_bundle_files.values():
                with open(path, "rb") as fh:
                    answer = client.post("/skills", files={"bundle": (path.name, fh)})
                assert answer.status_code == 201, answer.text
            submitted: list[dict[str, Any]] = []
            for k in range(6):
                answer = client.post(
                    "/compositions",
                    json={
                        "formula": "phi1 & phi2",
                        "method": "soft",
                        "options": {"alpha": 1 + k, "exact": False},
                    },
                )
                assert answer.status_code == 202, answer.text
                submitted.append(answer.json()["composition"])
            deadline = time.monotonic() + 300
            pending = {c["id"] for c in submitted}
            while pending:
                assert time.monotonic() < deadline, f"not done: {pending}"
                for cid in list(pending):
                    status = client.get(f"/compositions/{cid}").json()["status"]
                    assert status != "failed", client.get(f"/compositions/{cid}").json()
                    if status == "succeeded":
                        pending.discard(cid)
                time.sleep(0.2)
            jobs = client.get("/jobs", params={"limit": 50}).json()["data"]
        # the six compositions; beside them the registrations' jobs of the skills' own figures
        compositions = [j for j in jobs if j["kind"] == "composition"]
        assert len(compositions) == 6 and all(j["status"] == "succeeded" for j in compositions)
        assert {j["kind"] for j in jobs} == {"composition", "skill_exact"}
        assert all(j["status"] != "failed" for j in jobs)
        children = [c for c in _children(server.pid) if _alive(c)]
        assert len(children) >= 2  # the worker processes (and multiprocessing's tracker)
    finally:
        os.kill(server.pid, signal.SIGKILL)
        server.wait(timeout=30)
    deadline = time.monotonic() + 30
    while any(_alive(c) for c in children):
        assert time.monotonic() < deadline, "worker processes outlived the killed server"
        time.sleep(0.1)


def _sockets_of(pid: int) -> set[str]:
    inodes = set()
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return inodes
    for fd in fds:
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    return inodes


def _tcp_sockets(pid: int, port: int, state: str) -> int:
    """Process ``pid``'s TCP sockets on local port ``port`` in ``state`` (``/proc/net/tcp``'s
    hex code: ``01`` established, ``0A`` listening)."""
    mine = _sockets_of(pid)
    count = 0
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as rows:
            next(rows)
            for row in rows:
                fields = row.split()
                local, found, inode = fields[1], fields[3], fields[9]
                if found == state and int(local.rsplit(":", 1)[1], 16) == port and inode in mine:
                    count += 1
    return count


def _listeners(server: subprocess.Popen[bytes], port: int) -> set[int]:
    """The server's processes listening on ``port``."""
    return {pid for pid in _children(server.pid) if _tcp_sockets(pid, port, "0A")}


def _wait_listening(
    server: subprocess.Popen[bytes], port: int, until: Callable[[set[int]], bool]
) -> set[int]:
    """Wait (at most 120 s) until ``until(listeners)`` holds; the listeners then."""
    deadline = time.monotonic() + 120
    while not until(found := _listeners(server, port)):
        assert server.poll() is None and time.monotonic() < deadline, "no such listeners"
        time.sleep(0.2)
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_two_processes_share_the_connections(tmp_path: Path) -> None:
    """32 keep-alive clients of ``serve --workers 2`` land on both processes, not on one."""
    port = _free_port()
    env = {**os.environ, "SKILLBANK_DATABASE_URL": f"sqlite:///{tmp_path}/spread.db"}
    server = _serve_two(port, env, tmp_path)
    clients: list[socket.socket] = []
    try:
        # both processes listening (a process still starting has no socket to be given)
        _wait_listening(server, port, lambda found: len(found) == 2)
        request = f"GET /api/v1/healthz HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode()
        for _ in range(32):
            client = socket.create_connection(("127.0.0.1", port), timeout=30)
            clients.append(client)
            client.sendall(request)
            assert client.recv(65536).startswith(b"HTTP/1.1 200")  # answered, kept alive
        held = {pid: _tcp_sockets(pid, port, "01") for pid in _children(server.pid)}
        serving = sorted(n for n in held.values() if n)
        assert sum(serving) == 32, held
        assert len(serving) == 2 and serving[0] >= 4, held  # binomial(32, 1/2): P(< 4) ~ 1e-6
    finally:
        for client in clients:
            client.close()
        server.terminate()
        server.wait(timeout=60)
    assert server.returncode == 0


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_REUSEPORT")
def test_a_second_server_on_a_taken_port_is_refused(tmp_path: Path) -> None:
    """Workers listen with SO_REUSEPORT; a port another process listens on (with it too) is
    still refused, not shared."""
    with socket.socket() as taken:
        taken.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        env = {**os.environ, "SKILLBANK_DATABASE_URL": f"sqlite:///{tmp_path}/taken.db"}
        done = subprocess.run(
            [sys.executable, "-m", "skillbank", "serve", "--workers", "2", "--port", str(port)],
            env=env,
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert done.returncode != 0
    assert f"cannot listen on 127.0.0.1:{port}" in done.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_that_dies_is_started_again(tmp_path: Path) -> None:
    port = _free_port()
    env = {**os.environ, "SKILLBANK_DATABASE_URL": f"sqlite:///{tmp_path}/restart.db"}
    server = _serve_two(port, env, tmp_path)
    try:
        first = _wait_listening(server, port, lambda found: len(found) == 2)
        os.kill(min(first), signal.SIGKILL)
        _wait_listening(server, port, lambda found: len(found) == 2 and found != first)
        assert httpx.get(f"http://127.0.0.1:{port}/api/v1/healthz", timeout=10).is_success
    finally:
        server.terminate()
        server.wait(timeout=60)
    assert server.returncode == 0


def test_a_worker_socket_turns_nagle_off_on_its_connections() -> None:
    # uvicorn serves a worker's socket through asyncio, which sets TCP_NODELAY only on
    # connections whose socket says TCP; with Nagle's algorithm on, an answer's body (written
    # after its head) waited for the client's delayed ACK, about 40 ms on every request
    from skillbank.api.serve import _worker_socket

    port = _free_port()

    async def accept_one() -> int:
        loop = asyncio.get_running_loop()
        accepted: asyncio.Future[int] = loop.create_future()

        class Probe(asyncio.Protocol):
            def connection_made(self, transport: asyncio.BaseTransport) -> None:
                raw = transport.get_extra_info("socket")
                accepted.set_result(raw.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY))

        server = await loop.create_server(Probe, sock=_worker_socket("127.0.0.1", port))
        async with server:
            _, writer = await asyncio.open_connection("127.0.0.1", port)
            try:
                return await asyncio.wait_for(accepted, 10)
            finally:
                writer.close()

    assert asyncio.run(accept_one()) != 0
