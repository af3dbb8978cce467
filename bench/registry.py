"""Registry benchmark: bundle upload/download throughput, server memory, read latency.

Against a real ``skillbank serve`` (uvicorn subprocess) on 127.0.0.1:

* upload and download of a bundle with a large replay buffer (default 256 MiB), in MB/s,
  next to a plain file copy of the same bytes measured in the same run;
* the server's peak RSS above its idle footprint during each transfer (target: < 4 x chunk);
* ``GET /api/v1/skills/{name}`` latency p50/p99 under 32 concurrent clients and the server's
  CPU time per request (its processes' user + system time over the run), on SQLite and on
  PostgreSQL.

Run: ``.venv/bin/python bench/registry.py [--replay-mib 256] [--no-postgres]``
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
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


class Server:
    """``skillbank serve`` in a subprocess."""

    def __init__(self, database_url: str, chunk_size: int, workers: int = 1) -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.env = {
            **os.environ,
            "SKILLBANK_DATABASE_URL": database_url,
            "SKILLBANK_CHUNK_SIZE": str(chunk_size),
        }
        self.url = f"http://127.0.0.1:{self.port}"
        self.cli([sys.executable, "-m", "skillbank.cli", "db", "upgrade"])
        out = self.cli(
            [sys.executable, "-m", "skillbank.cli", "token", "create", "--scope", "write", "--json"]
        )
        self.token = json.loads(out)["token"]
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "skillbank.cli",
                "serve",
                "--workers",
                str(workers),
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ],
            env=self.env,
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{self.url}/api/v1/healthz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    raise RuntimeError("server did not start") from None
                time.sleep(0.1)

    def cli(self, argv: list[str]) -> str:
        done = subprocess.run(argv, env=self.env, capture_output=True, text=True, check=True)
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


async def _latency(url: str, clients: int, per_client: int) -> list[float]:
    samples: list[float] = []
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=60) as http:

        async def worker() -> None:
            for _ in range(per_client):
                start = time.perf_counter()
                answer = await http.get("/api/v1/skills/reach_b")
                samples.append(time.perf_counter() - start)
                if answer.status_code != 200:
                    raise RuntimeError(answer.text)

        await asyncio.gather(*(worker() for _ in range(clients)))
    return samples


def latency(server: Server, small: Path, clients: int, per_client: int) -> dict[str, float]:
    """p50/p99 (ms) of GET /skills/{name} with ``clients`` concurrent clients."""
    with Client(server.url, token=server.token) as client:
        for _ in range(3):
            client.register_skill(small)
    asyncio.run(_latency(server.url, clients, 5))  # warm up connections and caches
    cpu = cpu_seconds(server.proc.pid)
    start = time.perf_counter()
    samples = sorted(asyncio.run(_latency(server.url, clients, per_client)))
    elapsed = time.perf_counter() - start
    cpu = cpu_seconds(server.proc.pid) - cpu
    return {
        "p50_ms": 1e3 * statistics.median(samples),
        "p99_ms": 1e3 * samples[int(0.99 * (len(samples) - 1))],
        "requests": float(len(samples)),
        "rate": len(samples) / elapsed,
        "server_cpu_ms": 1e3 * cpu / len(samples),
    }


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


def report(
    label: str, copy: float, t: dict[str, float], lat: dict[str, float], target: int, n: int
) -> None:
    """Print one backend's figures."""
    print(f"\n[{label}]")
    print(f"  plain file copy        {copy:9.1f} MB/s  (baseline)")
    for key, what in (("upload", "POST /skills"), ("download", "GET .../bundle")):
        rate = t[f"{key}_mbs"]
        print(f"  {key:8s} {what:14s} {rate:9.1f} MB/s  {rate / copy:6.3f} x copy")
    print(
        f"  server peak RSS above idle: upload {t['upload_peak_mib']:.1f} MiB, "
        f"download {t['download_peak_mib']:.1f} MiB (target < {target} MiB)"
    )
    print(
        f"  GET /skills/{{name}}, {n} concurrent clients: p50 {lat['p50_ms']:.1f} ms, "
        f"p99 {lat['p99_ms']:.1f} ms ({int(lat['requests'])} requests), "
        f"server CPU {lat['server_cpu_ms']:.2f} ms per request (target <= 1)"
    )


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replay-mib", type=int, default=256)
    parser.add_argument("--chunk-mib", type=int, default=4)
    parser.add_argument("--clients", type=int, default=32)
    parser.add_argument("--requests", type=int, default=40, help="per client")
    parser.add_argument("--no-postgres", action="store_true")
    parser.add_argument(
        "--serve-workers",
        default="1,2",
        help="comma-separated `skillbank serve --workers` counts whose GET throughput is "
        "compared in the same run (the first is the baseline); empty to skip",
    )
    args = parser.parse_args(argv)
    chunk = args.chunk_mib * MiB
    with tempfile.TemporaryDirectory(prefix="skillbank-bench-") as tmp:
        work = Path(tmp)
        big, small = work / "big.zip", work / "small.zip"
        save_bundle(grid_bundle(args.replay_mib * MiB), big)
        save_bundle(grid_bundle(64 * 1024), small)
        backends = [("sqlite", f"sqlite:///{work / 'bench.db'}", None)]
        pg = None if args.no_postgres else create_pg_database()
        if pg is not None:
            backends.append(("postgresql", pg[1], pg[0]))
        print(f"bundle {big.stat().st_size / MiB:.1f} MiB, chunk {args.chunk_mib} MiB")
        for label, url, pg_name in backends:
            server = Server(url, chunk)
            try:
                copy = copy_rate(big, work)
                t = transfers(server, big, work)
                lat = latency(server, small, args.clients, args.requests)
            finally:
                server.stop()
                if pg_name:
                    drop_pg_database(pg_name)
            report(label, copy, t, lat, 4 * args.chunk_mib, args.clients)
            counts = [int(w) for w in args.serve_workers.split(",") if w.strip()]
            if counts:
                scaling(label, url, chunk, small, counts, args.clients, args.requests)
    return 0


def scaling(
    label: str, url: str, chunk: int, small: Path, counts: list[int], clients: int, per: int
) -> None:
    """GET /skills/{name} throughput of ``skillbank serve --workers W`` for each W, on a
    fresh database each (the first count is the baseline of the ratios)."""
    print(f"  serve --workers on {label}, {clients} clients:")
    base = None
    for workers in counts:
        if url.startswith("sqlite:///"):
            db_url = url.replace(".db", f"-w{workers}.db")
            pg_name = None
        else:
            made = create_pg_database(suffix=f"w{workers}")
            if made is None:
                return
            pg_name, db_url = made
        server = Server(db_url, chunk, workers=workers)
        try:
            lat = latency(server, small, clients, per)
        finally:
            server.stop()
            if pg_name:
                drop_pg_database(pg_name)
        base = base or lat["rate"]
        print(
            f"    {workers} process(es): {lat['rate']:7.0f} req/s ({lat['rate'] / base:4.2f}x), "
            f"p50 {lat['p50_ms']:.1f} ms, p99 {lat['p99_ms']:.1f} ms, "
            f"server CPU {lat['server_cpu_ms']:.2f} ms/request"
        )


if __name__ == "__main__":
    sys.exit(main())
