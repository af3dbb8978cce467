"""A real Ray cluster on this machine for tests and benchmarks: a head and nodes that join it
with ``ray start --address``, one CPU each, token authentication on (a token file every
member reads through ``RAY_AUTH_TOKEN_PATH``).

Every ``ray start`` runs in a process group of its own, so a node is found by its group's id
(the pid of the ``ray start`` that made it) and stopped without touching any other Ray process
on the machine (``ray stop`` would stop them all). The raylet starts each worker in a process
group of the worker's own, so stopping a node kills the group and every process descended from
it: a worker left running would go on with its task after its node is gone.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from serving import free_port

_NODES = """
import json, sys, ray
ray.init(address=sys.argv[1], log_to_driver=False)
print(json.dumps([
    {"id": n["NodeID"], "port": n["NodeManagerPort"], "alive": n["Alive"]} for n in ray.nodes()
]))
"""


def ray_command() -> str:
    """The ``ray`` command of this interpreter's environment."""
    return str(Path(sys.executable).with_name("ray"))


@dataclass(frozen=True)
class Process:
    """A process as ``/proc`` shows it."""

    parent: int
    group: int
    #: CPU seconds so far (user + system)
    cpu: float
    #: its command line, arguments joined by spaces
    command: str
    #: its niceness (Ray starts its workers at ``RAY_worker_niceness``, 15 by default)
    nice: int


def processes() -> dict[int, Process]:
    """Every process on this machine, by pid, from ``/proc``."""
    tick = os.sysconf("SC_CLK_TCK")
    table: dict[int, Process] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile
            continue
        # "pid (comm) state ppid pgrp ... utime stime ...": comm may hold spaces and parentheses
        fields = stat[stat.rindex(")") + 2 :].split()
        cpu = (int(fields[11]) + int(fields[12])) / tick
        table[int(entry.name)] = Process(
            int(fields[1]), int(fields[2]), cpu, command.strip(), int(fields[16])
        )
    return table


def node_processes(group: int) -> set[int]:
    """The processes of process group ``group`` and all their descendants."""
    table = processes()
    members = {pid for pid, process in table.items() if process.group == group}
    grown = True
    while grown:
        children = {pid for pid, process in table.items() if process.parent in members} - members
        members |= children
        grown = bool(children)
    return members


@dataclass
class Node:
    """A node started with ``ray start``: its process group and its raylet's port."""

    group: int
    port: int
    head: bool = False


@dataclass
class RayCluster:
    """Nodes of one CPU each on this machine; ``env`` is what a member or client needs."""

    root: Path = field(default_factory=lambda: Path(tempfile.mkdtemp(prefix="sbray-")))
    nodes: list[Node] = field(default_factory=list)
    port: int = field(default_factory=free_port)

    def __post_init__(self) -> None:
        token = self.root / "token"
        token.write_text(secrets.token_hex(32))
        token.chmod(0o600)
        self.env = {
            **os.environ,
            "RAY_AUTH_TOKEN_PATH": str(token),
            "RAY_USAGE_STATS_ENABLED": "0",
            # the members import skillbank from this checkout
            "PYTHONPATH": os.pathsep.join([str(Path.cwd()), os.environ.get("PYTHONPATH", "")]),
        }

    @property
    def address(self) -> str:
        """The head's address (``SKILLBANK_RAY_ADDRESS``)."""
        return f"127.0.0.1:{self.port}"

    def _start(self, *args: str, head: bool) -> Node:
        node_port = free_port()
        command = [
            ray_command(),
            "start",
            "--num-cpus=1",
            "--node-ip-address=127.0.0.1",
            f"--node-manager-port={node_port}",
            "--disable-usage-stats",
            *args,
        ]
        proc = subprocess.Popen(
            command,
            env=self.env,
            start_new_session=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        out, _ = proc.communicate(timeout=180)
        node = Node(proc.pid, node_port, head)
        self.nodes.append(node)
        if proc.returncode != 0:
            raise RuntimeError(f"ray start failed ({proc.returncode}):\n{out}")
        return node

    def start_head(self) -> Node:
        """Start the head node (no dashboard; its temporary files under ``root``)."""
        return self._start(
            "--head",
            f"--port={self.port}",
            "--include-dashboard=false",
            f"--temp-dir={self.root / 't'}",
            head=True,
        )

    def add_node(self) -> Node:
        """Start a node that joins the head (``ray start --address``)."""
        return self._start(f"--address={self.address}", head=False)

    def node_ids(self) -> dict[int, tuple[str, bool]]:
        """Each node's raylet port -> (its Ray node id, whether it is alive)."""
        done = subprocess.run(
            [sys.executable, "-c", _NODES, self.address],
            env=self.env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        if done.returncode != 0:
            raise RuntimeError(done.stderr)
        rows = json.loads(done.stdout.strip().splitlines()[-1])
        return {int(r["port"]): (str(r["id"]), bool(r["alive"])) for r in rows}

    def wait_alive(self, count: int, timeout: float = 60.0) -> None:
        """Wait until ``count`` nodes are alive."""
        deadline = time.monotonic() + timeout
        while sum(alive for _, alive in self.node_ids().values()) < count:
            if time.monotonic() > deadline:
                raise RuntimeError(f"fewer than {count} Ray nodes alive")
            time.sleep(0.5)

    def kill(self, node: Node) -> None:
        """Stop ``node`` at once: SIGKILL to its process group (raylet, agents) and to every
        process descended from it (the workers, each in a group of its own)."""
        for pid in node_processes(node.group):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)

    def stop(self) -> None:
        """Stop every node this cluster started (the head last) and remove its files."""
        for node in sorted(self.nodes, key=lambda n: n.head):
            self.kill(node)
        shutil.rmtree(self.root, ignore_errors=True)
