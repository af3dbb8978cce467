"""``skillbank serve`` on several processes: the supervisor and each worker process's app.

With ``--workers N`` (N > 1) :func:`run_processes` starts N processes. Each builds its own app
from the environment (:func:`worker_app`: the same ``SKILLBANK_*`` settings, which the CLI
exports before it starts them), with its own database pool and its own in-process job
executor. Jobs stay claimed exactly once: a claim is one conditional ``UPDATE`` of a queued row
(``SELECT ... FOR UPDATE SKIP LOCKED`` first on PostgreSQL; see :mod:`skillbank.registry.jobs`),
whichever process or thread makes it.

On Linux every worker listens on a socket of its own, all bound to the same address with
``SO_REUSEPORT``, and the kernel spreads new connections over them. With one shared socket (what
uvicorn's own supervisor does, and what other systems get) the worker that wakes first accepts
every waiting connection: under 32 keep-alive clients one worker held all 32 and the other none.

A worker process dies with the supervisor (``PR_SET_PDEATHSIG`` on Linux): a server killed
with ``kill -9`` leaves no process behind still serving or running jobs. A worker that exits
while the supervisor runs is started again; SIGINT or SIGTERM to the supervisor stops them all.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import multiprocessing
import os
import signal
import socket
import sys
import threading
from typing import Any

from fastapi import FastAPI

from skillbank.api.app import create_app
from skillbank.config import Settings
from skillbank.errors import ConfigError

logger = logging.getLogger(__name__)

#: The supervisor's pid, exported by the CLI for its worker processes.
PARENT_ENV = "SKILLBANK_SERVE_PARENT"
_PR_SET_PDEATHSIG = 1
#: The app each worker process serves (an import string: the workers build it themselves).
WORKER_APP = "skillbank.api.serve:worker_app"


def _die_with_parent() -> None:
    expected = os.environ.get(PARENT_ENV)
    if expected is None or not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if str(os.getppid()) != expected:  # the supervisor died before the call above
        os._exit(1)


def worker_app() -> FastAPI:
    """The API app of one worker process, from the environment's settings."""
    _die_with_parent()
    return create_app(Settings())


def default_processes() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def reuse_port_available() -> bool:
    """Whether each worker can listen on its own socket (Linux's ``SO_REUSEPORT`` balancing)."""
    return sys.platform.startswith("linux") and hasattr(socket, "SO_REUSEPORT")


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def check_port_free(host: str, port: int) -> None:
    """Refuse (:class:`ConfigError`) an address something already listens on, with or without
    ``SO_REUSEPORT``: a plain bind is refused by both, so a second server never joins the
    first one's connections unnoticed."""
    with socket.socket(_family(host), socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as err:
            raise ConfigError(f"cannot listen on {host}:{port}: {err.strerror}") from err


def _worker_socket(host: str, port: int) -> socket.socket:
    # proto=IPPROTO_TCP, as getaddrinfo gives it: asyncio turns Nagle's algorithm off
    # (TCP_NODELAY) only on connections whose socket says TCP; without it every answer's body,
    # written after its head, waited for the client's delayed ACK (about 40 ms a request)
    sock = socket.socket(_family(host), socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.bind((host, port))
    return sock


def _run_worker(host: str, port: int, log_level: str, options: dict[str, Any]) -> None:
    """One worker process: its own socket on the shared address, uvicorn serving the app."""
    _die_with_parent()
    # uvicorn is the server; it loads in the worker process it runs
    import uvicorn  # noqa: PLC0415

    config = uvicorn.Config(
        WORKER_APP, factory=True, host=host, port=port, log_level=log_level, **options
    )
    uvicorn.Server(config).run(sockets=[_worker_socket(host, port)])


def run_processes(
    processes: int, host: str, port: int, log_level: str, options: dict[str, Any]
) -> None:
    """Serve on ``processes`` worker processes, each listening on its own ``SO_REUSEPORT``
    socket (see the module docstring), until SIGINT or SIGTERM; ``options`` are uvicorn
    ``Config`` keywords (the HTTP protocol)."""
    check_port_free(host, port)
    context = multiprocessing.get_context("spawn")
    stop = threading.Event()

    def start() -> multiprocessing.process.BaseProcess:
        worker = context.Process(target=_run_worker, args=(host, port, log_level, options))
        worker.start()
        return worker

    def on_signal(signum: int, _frame: object) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    workers = [start() for _ in range(processes)]
    try:
        while not stop.wait(0.5):
            for i, worker in enumerate(workers):
                if worker.exitcode is not None and not stop.is_set():
                    logger.warning(
                        "worker %s exited (%s); starting another", worker.pid, worker.exitcode
                    )
                    workers[i] = start()
    finally:
        for worker in workers:
            if worker.exitcode is None:
                worker.terminate()  # SIGTERM: uvicorn's graceful shutdown
        for worker in workers:
            worker.join(timeout=30)
            if worker.exitcode is None:
                worker.kill()
                worker.join()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
