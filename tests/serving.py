"""A real ``skillbank serve`` in a subprocess, and the ``skillbank`` command, for tests.

Used by the tests that kill a server (``tests/api/test_kill.py``) and by the attack suite
(``tests/attack``), which talk to it over real HTTP.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

HEALTH = "/api/v1/healthz"


def server_env(database_url: str, **settings: object) -> dict[str, str]:
    """The environment of a server (and of its commands) on ``database_url``.

    ``settings`` become ``SKILLBANK_<NAME>`` variables; this checkout comes first on the path.
    """
    env = {**os.environ, "SKILLBANK_DATABASE_URL": database_url}
    env.update({f"SKILLBANK_{k.upper()}": str(v) for k, v in settings.items()})
    env["PYTHONPATH"] = os.pathsep.join([str(Path.cwd()), env.get("PYTHONPATH", "")])
    return env


def cli(env: dict[str, str], *args: str) -> str:
    """Run ``skillbank *args`` in ``env``; its standard output (a failure fails the test)."""
    done = subprocess.run(
        [sys.executable, "-m", "skillbank.cli", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


@contextlib.contextmanager
def cli_in_background(env: dict[str, str], *args: str) -> Iterator[Future[str]]:
    """Run ``skillbank *args`` while the block runs; its output, once the block is left."""
    with ThreadPoolExecutor(max_workers=1) as pool:
        yield pool.submit(cli, env, *args)


def free_port() -> int:
    """A loopback port nothing listens on (at the time of asking)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """`skillbank serve` in a subprocess."""

    def __init__(self, env: dict[str, str]) -> None:
        self.port = free_port()
        self.env = env
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "skillbank.cli",
                "serve",
                "--workers",
                "1",  # one process: the pid whose memory is measured is the one serving
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ],
            env=self.env,
        )
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{self.url}{HEALTH}", timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            assert self.proc.poll() is None, "server exited"
            time.sleep(0.1)
        raise RuntimeError("server did not start")

    def rss_kib(self) -> int:
        """The server's resident memory (VmRSS), in KiB."""
        for line in Path(f"/proc/{self.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        raise RuntimeError("no VmRSS")

    def kill(self) -> None:
        assert self.proc is not None
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=30)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=30)


class RssPeak:
    """The peak resident memory of a process while the block runs, sampled every 5 ms (KiB)."""

    def __init__(self, server: Server) -> None:
        self.server, self.before, self.peak = server, server.rss_kib(), 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, self.server.rss_kib())
            time.sleep(0.005)

    def __enter__(self) -> RssPeak:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self.server.rss_kib())

    @property
    def growth_mib(self) -> float:
        return (self.peak - self.before) / 1024


@dataclass
class Answer:
    """A response read off a raw socket, and how much of the request body had gone out."""

    status: int
    headers: dict[str, str]
    body: bytes
    sent: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def json(self) -> Any:
        return json.loads(self.body)


def _parse(raw: bytes) -> tuple[int, dict[str, str], bytes] | None:
    head, sep, rest = raw.partition(b"\r\n\r\n")
    if not sep:
        return None
    lines = head.decode("latin-1").split("\r\n")
    headers = {}
    for line in lines[1:]:
        name, _, value = line.partition(":")
        headers[name.strip().lower()] = value.strip()
    length = int(headers.get("content-length", "0"))
    if len(rest) < length:
        return None
    return int(lines[0].split()[1]), headers, rest[:length]


def stream_request(
    port: int,
    method: str,
    path: str,
    headers: dict[str, str],
    total: int,
    *,
    chunked: bool = False,
    prefix: bytes = b"",
    piece: bytes = b"[" * 65536,
    timeout: float = 60.0,
) -> Answer:
    """Send a request whose body of ``total`` bytes goes out while the answer is awaited.

    The body, ``prefix`` then copies of ``piece``, is sent piece by piece (with
    ``Content-Length``, or chunked without it) until the server answers or all of it is sent;
    ``Answer.sent`` says how much went out before the answer came. Sending stops at the
    answer, as a client does.
    """
    sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    framing = {"Transfer-Encoding": "chunked"} if chunked else {"Content-Length": str(total)}
    head = f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n" + "".join(
        f"{k}: {v}\r\n" for k, v in {**headers, **framing}.items()
    )
    sock.sendall(head.encode() + b"\r\n")
    if prefix:
        sock.sendall(f"{len(prefix):x}\r\n".encode() + prefix + b"\r\n" if chunked else prefix)
    frame = f"{len(piece):x}\r\n".encode() + piece + b"\r\n" if chunked else piece
    sent, raw, pending, deadline = len(prefix), b"", b"", time.monotonic() + timeout
    try:
        sock.setblocking(False)
        while (parsed := _parse(raw)) is None:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no answer after {sent} bytes")
            if not pending and sent < total:
                pending, sent = frame, sent + len(piece)
                if sent >= total and chunked:
                    pending += b"0\r\n\r\n"
            readable, writable, _ = select.select([sock], [sock] if pending else [], [], 1.0)
            if readable:
                try:
                    data = sock.recv(1 << 16)
                except ConnectionResetError:
                    data = b""
                if not data:
                    parsed = _parse(raw)
                    if parsed is None:
                        raise ConnectionError(f"closed without an answer after {sent} bytes")
                    break
                raw += data
            elif writable:
                try:
                    pending = pending[sock.send(pending) :]
                except BlockingIOError:
                    pass
                except (BrokenPipeError, ConnectionResetError):
                    pending, total = b"", sent  # the server stopped reading: await its answer
    finally:
        sock.close()
    status, answer_headers, body = parsed
    return Answer(status, answer_headers, body, sent)
