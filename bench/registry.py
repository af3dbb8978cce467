"""Registry benchmark: bundle upload/download throughput, server memory, read latency.

Against a real ``skillbank serve`` (uvicorn subprocess) on 127.0.0.1:

* upload and download of a bundle with a large replay buffer (default 256 MiB), in MB/s,
  next to a plain file copy of the same bytes measured in the same run;
* the server's peak RSS above its idle footprint during each transfer (target: < 4 x chunk);
* ``GET /api/v1/skills/{name}`` throughput and latency p50/p99 under 32 concurrent
  connections and the server's CPU time per request (its processes' user + system time over
  the run), on SQLite and on PostgreSQL, for each ``--serve-workers`` count;
* MLflow's registry server (``mlflow server``, the ``bench`` extra) on the same database
  kind, loaded the same way with ``GET /api/2.0/mlflow/registered-models/get`` of one
  registered model with one version, beside skillbank with ratios (skipped with a message
  when mlflow is not installed).

The load generator is ``wrk`` (C, one thread) when it is on the PATH, else an httpx asyncio
client in this process; the report says which ran, and each row gives the generator's own CPU
time per request (wrk's user + system time). ``--pipeline D`` makes wrk write ``D`` requests
at a time on each connection (HTTP/1.1 pipelining, a Lua script): the generator then spends
a fraction of its per-request CPU, which is what lets a 2-core machine that also runs the
generator show what a second server process adds. wrk records no latency for such a run
(``nan``): latencies come from runs without it. With ``taskset`` and at least two cores,
the generator is pinned to the last core and the server's processes to the first ones (all
of them when it has as many processes as there are cores, the generator then sharing one):
the server then never competes with the generator on a one-process run.

``--token`` makes each skillbank GET present the server's token (the lookup of a token costs
every authenticated request).

``--baseline-src DIR`` runs every skillbank GET measurement a second time with the server
imported from another checkout (``git worktree add DIR <commit>``), for before/after figures
from the same run.

The list and search routes (``GET /api/v1/skills`` unfiltered and filtered by tags, world,
creator, fingerprint, time and text) are measured on a registry of ``--search-skills`` skills
(10,000 by default; 0 skips them) beside a detail read of the same server, by
:mod:`registry_search` (``--search-only``: those figures alone).

Run: ``.venv/bin/python bench/registry.py [--replay-mib 256] [--no-postgres]``
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import resource
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

from skillbank.client import Client
from skillbank.skills.bundle import BundleManifest, SkillBundle, save_bundle

MiB = 1024 * 1024
PG_URL = os.environ.get(
    "SKILLBANK_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)


def grid_bundle(replay_bytes: int, name: str = "reach_b") -> SkillBundle:
    """A grid-world skill for ``F b`` whose replay buffer takes about ``replay_bytes``."""
    from skillbank.automata import to_fspa
    from skillbank.sim import world_signature
    from skillbank.spec import parse

    signature = world_signature("skillbank/GridWorld-v0")
    fspa = to_fspa(parse("F b", signature), signature)
    per_row = 4 * 2 + 8 + 4 + 4 * 2 + 1 + 8 + 8  # obs, action, reward, next_obs, done, q, q'
    n = max(replay_bytes // per_row, 1)
    rng = np.random.default_rng(0)
    manifest = BundleManifest(
        name=name,
        spec="F b",
        world_id="skillbank/GridWorld-v0",
        signature=signature.to_dict(),
        fspa=fspa.to_json(),
        observation_space={"type": "box", "shape": [2], "low": [0, 0], "high": [7, 9]},
        action_space={"type": "discrete", "n": 5},
        algorithm="tabular_q",
        config={"algorithm": "tabular_q"},
        training_record={
            "algorithm": "tabular_q",
            "budget": 0,
            "wall_time_s": 0.0,
            "eval_episodes": 0,
            "eval_success_rate": 0.0,
            "eval_mean_return": 0.0,
        },
        discount=0.95,
        reward_mode="indicator",
        critic={
            "kind": "tabular",
            "arch": {
                "n_cells": 80,
                "n_fspa_states": fspa.n_states,
                "n_actions": 5,
                "width": 8,
                "height": 10,
                "order": "y_major",
            },
        },
    )
    replay = {
        "obs": rng.random((n, 2), dtype=np.float32),
        "actions": rng.integers(0, 5, n),
        "rewards": rng.random(n, dtype=np.float32),
        "next_obs": rng.random((n, 2), dtype=np.float32),
        "terminated": rng.random(n) < 0.01,
        "fspa_q": rng.integers(0, 2, n),
        "fspa_next_q": rng.integers(0, 2, n),
    }
    critic = {"table": rng.random((80, fspa.n_states, 5), dtype=np.float32)}
    return SkillBundle(manifest, critic, None, replay)


def rss_kib(pid: int, field: str = "VmRSS") -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise RuntimeError(field)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of ``pid`` and of every process below it (``--workers``)."""
    tick = os.sysconf("SC_CLK_TCK")
    total, todo = 0.0, [pid]
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError):
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick  # utime, stime
            for task in Path(f"/proc/{p}/task").iterdir():
                todo.extend(int(c) for c in (task / "children").read_text().split())
    return total


class RssSampler:
    """Samples a process's RSS every few milliseconds; ``peak`` in KiB."""

    def __init__(self, pid: int) -> None:
        self.pid, self.peak, self._stop = pid, 0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak = max(self.peak, rss_kib(self.pid))
            time.sleep(0.002)

    def __enter__(self) -> RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, rss_kib(self.pid, "VmHWM"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_for(url: str, proc: subprocess.Popen[bytes], what: str, timeout: float = 120) -> None:
    """Poll ``url`` until it answers 200 (``proc`` must not exit meanwhile)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if httpx.get(url, timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        if time.monotonic() > deadline or proc.poll() is not None:
            raise RuntimeError(f"{what} did not start")
        time.sleep(0.1)


def pinned(argv: list[str], cpus: list[int] | None) -> list[str]:
    """``argv`` run under ``taskset`` on ``cpus`` (as it is when ``cpus`` is ``None``)."""
    if cpus is None:
        return argv
    return ["taskset", "-c", ",".join(map(str, cpus)), *argv]


class CpuPlan:
    """Which cores the server and the load generator run on (``None``: not pinned).

    With ``taskset`` and at least two cores usable, the generator takes the last core and a
    server of ``n`` processes the first ``n`` (all of them, the generator's included, when
    ``n`` is at least the number of cores).
    """

    def __init__(self, enabled: bool) -> None:
        self.cores = sorted(os.sched_getaffinity(0))
        self.enabled = enabled and len(self.cores) >= 2 and shutil.which("taskset") is not None

    def generator(self) -> list[int] | None:
        return self.cores[-1:] if self.enabled else None

    def server(self, processes: int) -> list[int] | None:
        if not self.enabled:
            return None
        if processes >= len(self.cores):
            return self.cores
        return self.cores[:processes]

    def describe(self, processes: int) -> str:
        server, gen = self.server(processes), self.generator()
        if server is None or gen is None:
            return "unpinned"
        return f"server on cpu {_cpus(server)}, generator on cpu {_cpus(gen)}"


def _cpus(cpus: list[int]) -> str:
    return ",".join(map(str, cpus))


class Server:
    """``skillbank serve`` in a subprocess (imported from ``src`` when given)."""

    def __init__(
        self,
        database_url: str,
        chunk_size: int,
        workers: int = 1,
        cpus: list[int] | None = None,
        src: Path | None = None,
    ) -> None:
        self.port = free_port()
        self.env = {
            **os.environ,
            "SKILLBANK_DATABASE_URL": database_url,
            "SKILLBANK_CHUNK_SIZE": str(chunk_size),
        }
        # ``python -m`` puts the working directory first on sys.path: the server runs in the
        # checkout it is to import (this one unless ``src`` is given)
        self.cwd = src or Path(__file__).resolve().parent.parent
        self.env["PYTHONPATH"] = str(self.cwd)
        self.url = f"http://127.0.0.1:{self.port}"
        self.cli([sys.executable, "-m", "skillbank.cli", "db", "upgrade"])
        out = self.cli(
            [sys.executable, "-m", "skillbank.cli", "token", "create", "--scope", "write", "--json"]
        )
        self.token = json.loads(out)["token"]
        argv = [sys.executable, "-m", "skillbank.cli", "serve", "--workers", str(workers)]
        argv += ["--port", str(self.port), "--log-level", "warning"]
        self.proc = subprocess.Popen(pinned(argv, cpus), env=self.env, cwd=self.cwd)
        wait_for(f"{self.url}/api/v1/healthz", self.proc, "skillbank serve")

    def cli(self, argv: list[str]) -> str:
        done = subprocess.run(
            argv, env=self.env, cwd=self.cwd, capture_output=True, text=True, check=True
        )
        return done.stdout

    def reset_peak(self) -> int:
        """Reset the kernel's peak-RSS counter (when allowed); the idle RSS in KiB."""
        with contextlib.suppress(OSError):
            Path(f"/proc/{self.proc.pid}/clear_refs").write_text("5")
        return rss_kib(self.proc.pid)

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=30)


def copy_rate(path: Path, workdir: Path) -> float:
    """MB/s of a plain file copy of ``path`` (cold destination, fsync excluded)."""
    dest = workdir / "copy.bin"
    start = time.perf_counter()
    shutil.copyfile(path, dest)
    elapsed = time.perf_counter() - start
    dest.unlink()
    return path.stat().st_size / MiB / elapsed


def transfers(server: Server, bundle_path: Path, workdir: Path) -> dict[str, float]:
    """Upload and download MB/s and the server's peak RSS above idle for each."""
    size_mb = bundle_path.stat().st_size / MiB
    out: dict[str, float] = {"bundle_mib": size_mb}
    with Client(server.url, token=server.token) as client:
        # one small registration and download first: imports and pools are then warm
        warm = client.register_skill(workdir / "small.zip")
        client.download_bundle(warm.name, warm.version, workdir / "warm.zip").unlink()
        idle = server.reset_peak()
        with RssSampler(server.proc.pid) as rss:
            start = time.perf_counter()
            version = client.register_skill(bundle_path)
            out["upload_s"] = time.perf_counter() - start
        out["upload_peak_mib"] = (rss.peak - idle) / 1024
        idle = server.reset_peak()
        with RssSampler(server.proc.pid) as rss:
            start = time.perf_counter()
            got = client.download_bundle(version.name, version.version, workdir / "down.zip")
            out["download_s"] = time.perf_counter() - start
        out["download_peak_mib"] = (rss.peak - idle) / 1024
        if got.read_bytes() != bundle_path.read_bytes():
            raise RuntimeError("downloaded bundle differs from the uploaded one")
        got.unlink()
    out["upload_mbs"] = size_mb / out["upload_s"]
    out["download_mbs"] = size_mb / out["download_s"]
    return out


async def _httpx_load(
    url: str, clients: int, per_client: int, headers: dict[str, str]
) -> list[float]:
    samples: list[float] = []
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(limits=limits, timeout=60, headers=headers) as http:

        async def worker() -> None:
            for _ in range(per_client):
                start = time.perf_counter()
                answer = await http.get(url)
                samples.append(time.perf_counter() - start)
                if answer.status_code != 200:
                    raise RuntimeError(answer.text)

        await asyncio.gather(*(worker() for _ in range(clients)))
    return samples


_UNITS = {"us": 1e-3, "ms": 1.0, "s": 1e3}

# wrk's script for --pipeline: the request wrk would send (its method, path and -H headers),
# ``depth`` times in one write; wrk counts and times each answer
_PIPELINE_LUA = """
init = function(args)
  local depth = tonumber(args[1]) or 1
  local batch = {}
  for i = 1, depth do batch[i] = wrk.format() end
  pipelined = table.concat(batch)
end
request = function() return pipelined end
"""


def _wrk_ms(text: str) -> float:
    number = text.rstrip("usm")
    return float(number) * _UNITS[text[len(number) :]]


class LoadGenerator:
    """``wrk`` when it is installed (``prefer_wrk``), else httpx's asyncio client here."""

    def __init__(
        self,
        plan: CpuPlan,
        prefer_wrk: bool,
        seconds: float,
        per_client: int,
        pipeline: int = 1,
        workdir: Path | None = None,
    ) -> None:
        self.plan, self.seconds, self.per_client = plan, seconds, per_client
        self.wrk = shutil.which("wrk") if prefer_wrk else None
        self.pipeline = pipeline
        self.script: Path | None = None
        if pipeline > 1:
            if self.wrk is None:
                raise RuntimeError("--pipeline needs wrk on the PATH")
            self.script = Path(workdir or tempfile.gettempdir()) / "pipeline.lua"
            self.script.write_text(_PIPELINE_LUA)

    @property
    def name(self) -> str:
        if self.wrk is not None:
            deep = f", {self.pipeline} requests pipelined" if self.pipeline > 1 else ""
            return f"wrk (1 thread{deep}, {self.seconds:g} s per run)"
        return f"httpx asyncio client in the bench process ({self.per_client} requests a client)"

    def run(
        self, url: str, clients: int, warm: bool = False, headers: dict[str, str] | None = None
    ) -> dict[str, float]:
        """Requests, req/s, p50 and p99 (ms) of GETs of ``url`` on ``clients`` connections."""
        headers = headers or {}
        if self.wrk is not None:
            return self._wrk(url, clients, 1.0 if warm else self.seconds, headers)
        cpus = self.plan.generator()
        before = os.sched_getaffinity(0)
        if cpus is not None:
            os.sched_setaffinity(0, cpus)
        try:
            start, cpu = time.perf_counter(), time.process_time()
            per_client = 5 if warm else self.per_client
            samples = sorted(asyncio.run(_httpx_load(url, clients, per_client, headers)))
            elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
        finally:
            os.sched_setaffinity(0, before)
        return {
            "requests": float(len(samples)),
            "rate": len(samples) / elapsed,
            "p50_ms": 1e3 * statistics.median(samples),
            "p99_ms": 1e3 * samples[int(0.99 * (len(samples) - 1))],
            "generator_cpu_ms": 1e3 * cpu / len(samples),
        }

    def _wrk(
        self, url: str, clients: int, seconds: float, headers: dict[str, str]
    ) -> dict[str, float]:
        assert self.wrk is not None
        argv = [self.wrk, "-t1", f"-c{clients}", f"-d{seconds:g}s", "--latency", "--timeout=30s"]
        for name, value in headers.items():
            argv += ["-H", f"{name}: {value}"]
        argv.append(url)
        if self.script is not None:
            argv[-1:-1] = ["-s", str(self.script)]
            argv += ["--", str(self.pipeline)]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = subprocess.run(
            pinned(argv, self.plan.generator()), capture_output=True, text=True, check=True
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        out, lines = done.stdout, done.stdout.splitlines()
        if "Non-2xx" in out or "Socket errors" in out:
            raise RuntimeError(f"wrk saw errors:\n{out}")
        words = {line.split()[0]: line.split() for line in lines if line.strip()}
        requests = next(float(line.split()[0]) for line in lines if "requests in" in line)
        return {
            "requests": requests,
            "rate": float(words["Requests/sec:"][1]),
            # wrk records no latency for a scripted (pipelined) request
            "p50_ms": _wrk_ms(words["50%"][1]) if self.script is None else float("nan"),
            "p99_ms": _wrk_ms(words["99%"][1]) if self.script is None else float("nan"),
            "generator_cpu_ms": 1e3 * cpu / max(requests, 1.0),
        }


def measure_get(
    gen: LoadGenerator, pid: int, url: str, clients: int, headers: dict[str, str] | None = None
) -> dict[str, float]:
    """Load ``url`` (warmed first) and add the server's CPU ms per request (``pid`` and below)."""
    with httpx.Client(timeout=60, headers=headers) as http:  # imports done, caches filled
        for _ in range(20):
            http.get(url).raise_for_status()
    gen.run(url, clients, warm=True, headers=headers)  # connections and pools warm
    time.sleep(1.0)  # what the warm-up left queued is served
    cpu = cpu_seconds(pid)
    lat = gen.run(url, clients, headers=headers)
    if not lat["requests"]:
        raise RuntimeError(f"no request to {url} was answered")
    lat["server_cpu_ms"] = 1e3 * (cpu_seconds(pid) - cpu) / lat["requests"]
    return lat


def skill_url(server: Server) -> str:
    return f"{server.url}/api/v1/skills/reach_b"


def latency(
    server: Server, small: Path, gen: LoadGenerator, clients: int, token: bool = False
) -> dict[str, float]:
    """req/s, p50/p99 (ms) of GET /skills/{name} on ``clients`` connections, server CPU
    (``token``: each GET presents the server's token)."""
    with Client(server.url, token=server.token) as client:
        for _ in range(3):
            client.register_skill(small)
    headers = {"Authorization": f"Bearer {server.token}"} if token else None
    return measure_get(gen, server.proc.pid, skill_url(server), clients, headers)


def create_pg_database(suffix: str = "") -> tuple[str, str] | None:
    import sqlalchemy as sa

    name = f"skillbank_bench_{os.getpid()}{suffix}"
    try:
        admin = sa.create_engine(PG_URL, isolation_level="AUTOCOMMIT")
        with admin.connect() as conn:
            conn.execute(sa.text(f'CREATE DATABASE "{name}"'))
        admin.dispose()
    except Exception as exc:  # no server: the PostgreSQL rows are skipped
        print(f"PostgreSQL unavailable ({type(exc).__name__}); skipping it")
        return None
    url = sa.make_url(PG_URL).set(database=name).render_as_string(hide_password=False)
    return name, url


def drop_pg_database(name: str) -> None:
    import sqlalchemy as sa

    admin = sa.create_engine(PG_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


def mlflow_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("mlflow") is not None


class MlflowServer:
    """``mlflow server`` (tracking and model registry) in a subprocess, one worker."""

    def __init__(self, database_url: str, workdir: Path, cpus: list[int] | None) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        artifacts = workdir / f"mlartifacts-{self.port}"
        argv = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", database_url]
        argv += ["--default-artifact-root", artifacts.as_uri(), "--host", "127.0.0.1"]
        argv += ["--port", str(self.port), "--workers", "1"]
        # its job runner and huey consumers (a dozen processes) serve no registry request
        env = {
            **os.environ,
            "MLFLOW_LOGGING_LEVEL": "WARNING",
            "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false",
        }
        self.proc = subprocess.Popen(
            pinned(argv, cpus), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        wait_for(f"{self.url}/health", self.proc, "mlflow server", timeout=300)

    def register(self, name: str) -> str:
        """One registered model with one version; the URL of its GET."""
        api = f"{self.url}/api/2.0/mlflow"
        with httpx.Client(timeout=60) as http:
            http.post(f"{api}/registered-models/create", json={"name": name}).raise_for_status()
            run = http.post(f"{api}/runs/create", json={"experiment_id": "0"})
            run_id = run.raise_for_status().json()["run"]["info"]["run_id"]
            body = {"name": name, "source": f"runs:/{run_id}/model", "run_id": run_id}
            http.post(f"{api}/model-versions/create", json=body).raise_for_status()
            url = f"{api}/registered-models/get?name={name}"
            answer = http.get(url)
            answer.raise_for_status()
            if len(answer.json()["registered_model"]["latest_versions"]) != 1:
                raise RuntimeError(f"unexpected MLflow answer: {answer.text}")
        return url

    def stop(self) -> None:
        """Stop the server and every process below it (its uvicorn or gunicorn workers)."""
        import signal

        children = _descendants(self.proc.pid)
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for pid in children:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        with contextlib.suppress(OSError):
            for task in Path(f"/proc/{p}/task").iterdir():
                kids = [int(c) for c in (task / "children").read_text().split()]
                out.extend(kids)
                todo.extend(kids)
    return out


def mlflow_url(url: str) -> str:
    """The SQLAlchemy URL mlflow opens (psycopg2's ``postgresql://`` for PostgreSQL)."""
    return url.replace("postgresql+psycopg://", "postgresql://", 1)


def mlflow_beside(
    label: str, url: str, workdir: Path, gen: LoadGenerator, plan: CpuPlan, clients: int
) -> dict[str, float] | None:
    """GET of one registered model on MLflow's server on a fresh database of ``label``'s kind."""
    if not mlflow_available():
        print("  MLflow: not installed (pip install -c constraints.txt -e '.[bench]'); skipped")
        return None
    pg_name = None
    if url.startswith("sqlite:///"):
        db_url = f"sqlite:///{workdir / 'mlflow.db'}"
    else:
        made = create_pg_database(suffix="mlflow")
        if made is None:
            return None
        pg_name, db_url = made
    try:
        server = MlflowServer(mlflow_url(db_url), workdir, plan.server(1))
        try:
            return measure_get(gen, server.proc.pid, server.register("reach_b"), clients)
        finally:
            server.stop()
    finally:
        if pg_name:
            drop_pg_database(pg_name)


def report(label: str, copy: float, t: dict[str, float], target: int) -> None:
    """Print one backend's transfer figures."""
    print(f"\n[{label}]")
    print(f"  plain file copy        {copy:9.1f} MB/s  (baseline)")
    for key, what in (("upload", "POST /skills"), ("download", "GET .../bundle")):
        rate = t[f"{key}_mbs"]
        print(f"  {key:8s} {what:14s} {rate:9.1f} MB/s  {rate / copy:6.3f} x copy")
    print(
        f"  server peak RSS above idle: upload {t['upload_peak_mib']:.1f} MiB, "
        f"download {t['download_peak_mib']:.1f} MiB (target < {target} MiB)"
    )


def get_line(what: str, lat: dict[str, float], base: dict[str, float] | None = None) -> str:
    """One row of GET figures (ratios against ``base`` when given)."""
    line = (
        f"    {what:34s} {lat['rate']:7.0f} req/s  p50 {lat['p50_ms']:6.1f} ms  "
        f"p99 {lat['p99_ms']:6.1f} ms  server CPU {lat['server_cpu_ms']:5.2f} ms/req"
    )
    if "generator_cpu_ms" in lat:
        line += f"  generator CPU {lat['generator_cpu_ms']:5.3f} ms/req"
    if base is not None:
        line += (
            f"  ({lat['rate'] / base['rate']:4.2f}x req/s, "
            f"{lat['server_cpu_ms'] / base['server_cpu_ms']:4.2f}x CPU)"
        )
    return line


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replay-mib", type=int, default=256)
    parser.add_argument("--chunk-mib", type=int, default=4)
    parser.add_argument("--clients", type=int, default=32, help="concurrent connections")
    parser.add_argument("--seconds", type=float, default=10.0, help="per wrk run")
    parser.add_argument("--requests", type=int, default=40, help="per client (httpx generator)")
    parser.add_argument("--no-postgres", action="store_true")
    parser.add_argument("--no-transfers", action="store_true", help="GET figures only")
    parser.add_argument("--no-mlflow", action="store_true")
    parser.add_argument("--no-pin", action="store_true", help="run without taskset")
    parser.add_argument(
        "--token", action="store_true", help="skillbank's GETs present a bearer token"
    )
    parser.add_argument(
        "--generator", choices=("wrk", "httpx"), default="wrk", help="wrk falls back to httpx"
    )
    parser.add_argument(
        "--pipeline",
        type=int,
        default=1,
        help="requests wrk writes at a time on each connection (HTTP/1.1 pipelining)",
    )
    parser.add_argument(
        "--serve-workers",
        default="1,2",
        help="comma-separated `skillbank serve --workers` counts whose GET throughput is "
        "compared in the same run (the first is the baseline)",
    )
    parser.add_argument(
        "--baseline-src",
        type=Path,
        help="a checkout whose server is measured beside this one's (before/after)",
    )
    parser.add_argument(
        "--search-skills",
        type=int,
        default=10_000,
        help="skills in the registry the list and search routes are measured on (0: skip)",
    )
    parser.add_argument(
        "--search-clients", type=int, default=1, help="connections loading each search"
    )
    parser.add_argument(
        "--search-only", action="store_true", help="the list and search figures alone"
    )
    args = parser.parse_args(argv)
    if args.search_only and args.search_skills < 2:
        parser.error("--search-only needs --search-skills of at least 2")
    chunk = args.chunk_mib * MiB
    plan = CpuPlan(not args.no_pin)
    counts = [int(w) for w in args.serve_workers.split(",") if w.strip()] or [1]
    with_token = ", skillbank's GETs with a token" if args.token else ""
    with tempfile.TemporaryDirectory(prefix="skillbank-bench-") as tmp:
        work = Path(tmp)
        gen = LoadGenerator(
            plan, args.generator == "wrk", args.seconds, args.requests, args.pipeline, work
        )
        print(f"load generator: {gen.name}, {args.clients} connections{with_token}")
        print(f"pinning: {'taskset, cores ' + _cpus(plan.cores) if plan.enabled else 'none'}")
        big, small = work / "big.zip", work / "small.zip"
        if not (args.no_transfers or args.search_only):
            save_bundle(grid_bundle(args.replay_mib * MiB), big)
            print(f"bundle {big.stat().st_size / MiB:.1f} MiB, chunk {args.chunk_mib} MiB")
        save_bundle(grid_bundle(64 * 1024), small)
        backends = [("sqlite", f"sqlite:///{work / 'bench.db'}", None)]
        pg = None if args.no_postgres else create_pg_database()
        if pg is not None:
            backends.append(("postgresql", pg[1], pg[0]))
        for label, url, pg_name in backends:
            if args.search_skills >= 2:
                search_once(label, url, chunk, small, gen, plan, args)
            if args.search_only:
                if pg_name:
                    drop_pg_database(pg_name)
                continue
            try:
                if not args.no_transfers:
                    server = Server(url, chunk)
                    try:
                        copy = copy_rate(big, work)
                        t = transfers(server, big, work)
                    finally:
                        server.stop()
                    report(label, copy, t, 4 * args.chunk_mib)
            finally:
                if pg_name:
                    drop_pg_database(pg_name)
            print(f"\n[{label}] GET, {args.clients} connections")
            ours = scaling(label, url, chunk, small, counts, gen, plan, args)
            if not args.no_mlflow:
                theirs = mlflow_beside(label, url, work, gen, plan, args.clients)
                if theirs is not None:
                    print(get_line("MLflow registered-models/get, 1 proc", theirs, ours))
                    print(
                        f"    skillbank / MLflow: {ours['rate'] / theirs['rate']:.2f}x req/s, "
                        f"p99 {ours['p99_ms']:.1f} vs {theirs['p99_ms']:.1f} ms, server CPU "
                        f"{ours['server_cpu_ms']:.2f} vs {theirs['server_cpu_ms']:.2f} ms/req"
                    )
    return 0


def search_once(
    label: str,
    url: str,
    chunk: int,
    small: Path,
    gen: LoadGenerator,
    plan: CpuPlan,
    args: argparse.Namespace,
) -> None:
    """The list and search figures (:mod:`registry_search`) on a fresh database."""
    from registry_search import run_search

    pg_name = None
    if url.startswith("sqlite:///"):
        db_url = url.replace(".db", "-search.db")
    else:
        made = create_pg_database(suffix="search")
        if made is None:
            return
        pg_name, db_url = made
    try:
        run_search(label, db_url, chunk, small, gen, plan, args, Server, measure_get)
    finally:
        if pg_name:
            drop_pg_database(pg_name)


def scaling(
    label: str,
    url: str,
    chunk: int,
    small: Path,
    counts: list[int],
    gen: LoadGenerator,
    plan: CpuPlan,
    args: argparse.Namespace,
) -> dict[str, float]:
    """GET /skills/{name} of ``skillbank serve --workers W`` for each W (and of the baseline
    checkout), on a fresh database each; the one-process figures of this checkout."""
    sources: list[tuple[str, Path | None]] = [("", None)]
    if args.baseline_src is not None:
        sources.insert(0, ("baseline ", args.baseline_src))
    first: dict[str, float] | None = None
    base_of: dict[int, dict[str, float]] = {}
    for workers in counts:
        for tag, src in sources:
            lat = serve_once(label, url, chunk, small, workers, gen, plan, args, src)
            if src is None and first is None:
                first = lat
            what = f"{tag}skillbank, {workers} proc ({plan.describe(workers)})"
            print(get_line(what, lat, base_of.get(workers) if src is None else None))
            if src is not None:
                base_of[workers] = lat
        if first is not None and workers != counts[0]:
            ratio = lat["rate"] / first["rate"]
            print(f"      {workers} processes / {counts[0]}: {ratio:.2f}x req/s")
    assert first is not None
    return first


def serve_once(
    label: str,
    url: str,
    chunk: int,
    small: Path,
    workers: int,
    gen: LoadGenerator,
    plan: CpuPlan,
    args: argparse.Namespace,
    src: Path | None,
) -> dict[str, float]:
    """One server of ``workers`` processes on a fresh database, loaded once."""
    if url.startswith("sqlite:///"):
        db_url = url.replace(".db", f"-{free_port()}.db")
        pg_name = None
    else:
        made = create_pg_database(suffix=f"w{workers}_{free_port()}")
        if made is None:
            raise RuntimeError("PostgreSQL went away")
        pg_name, db_url = made
    try:
        server = Server(db_url, chunk, workers=workers, cpus=plan.server(workers), src=src)
        try:
            return latency(server, small, gen, args.clients, args.token)
        finally:
            server.stop()
    finally:
        if pg_name:
            drop_pg_database(pg_name)


if __name__ == "__main__":
    sys.exit(main())
