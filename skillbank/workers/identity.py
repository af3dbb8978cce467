"""Who runs a job: worker ids that say which process on which host, and whether it is alive.

A worker id is ``<kind>@<host>:<pid>:<token>/<slot>``; ``token`` is drawn once per process, so
that a restarted server that happens to get its old pid back (pid 1 in a container) still
tells its predecessor's jobs from its own.
"""

from __future__ import annotations

import os
import re
import secrets
import socket
import sys
from dataclasses import dataclass, field

#: Drawn once per process: every executor of this process shares it (and so its jobs).
PROCESS_TOKEN = secrets.token_hex(4)
_PATTERN = re.compile(r"^(?P<kind>[a-z]+)@(?P<host>[^:]+):(?P<pid>\d+):(?P<token>[0-9a-f]+)/")


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


@dataclass(frozen=True)
class ProcessIdentity:
    """This process: host name, pid and a random per-process token (:data:`PROCESS_TOKEN`)."""

    host: str = field(default_factory=socket.gethostname)
    pid: int = field(default_factory=os.getpid)
    token: str = PROCESS_TOKEN

    def worker_id(self, kind: str, slot: int | str) -> str:
        """The id of worker ``slot`` of an executor of ``kind`` (``local``, ``ray``) here."""
        return f"{kind}@{self.host}:{self.pid}:{self.token}/{slot}"

    def lost_reason(self, worker_id: str | None) -> str | None:
        """Why the worker ``worker_id`` is certainly gone, or None if it may be alive.

        Only workers on this host can be judged: their process is gone, or it is this very
        process under an earlier token (a restart that reused the pid).
        """
        match = _PATTERN.match(worker_id or "")
        if match is None or match["host"] != self.host:
            return None
        pid, token = int(match["pid"]), match["token"]
        if pid == self.pid:
            if token == self.token:
                return None
            return f"{worker_id} belonged to an earlier process with pid {pid} (restarted)"
        if not _pid_alive(pid):
            return f"process {pid} of {worker_id} on {self.host} is gone"
        return None


def node_name() -> str:
    """The node this code runs on: the Ray node id inside a Ray worker or driver
    (``ray.get_runtime_context().get_node_id()``), else ``local:<host>``."""
    ray = sys.modules.get("ray")  # never imported here: only a process running Ray has it
    if ray is not None and ray.is_initialized():
        try:
            return str(ray.get_runtime_context().get_node_id())
        except Exception:  # a driver connected to no node (cannot happen once initialised)
            return f"local:{socket.gethostname()}"
    return f"local:{socket.gethostname()}"
