"""``skillbank serve`` on several processes: the app factory each worker process calls.

With ``--workers N`` (N > 1) uvicorn's supervisor starts N processes that share the listening
socket; each builds its own app from the environment (:func:`worker_app`: the same
``SKILLBANK_*`` settings, which the CLI exports before it starts them), with its own
database pool and its own in-process job executor. Jobs stay claimed exactly once: a claim
is one conditional ``UPDATE`` of a queued row (``SELECT ... FOR UPDATE SKIP LOCKED`` first on
PostgreSQL; see :mod:`skillbank.registry.jobs`), whichever process or thread makes it.

A worker process dies with the supervisor (``PR_SET_PDEATHSIG`` on Linux): a server killed
with ``kill -9`` leaves no process behind still serving or running jobs.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

from fastapi import FastAPI

from skillbank.api.app import create_app
from skillbank.config import Settings

#: The supervisor's pid, exported by the CLI for its worker processes.
PARENT_ENV = "SKILLBANK_SERVE_PARENT"
_PR_SET_PDEATHSIG = 1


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
