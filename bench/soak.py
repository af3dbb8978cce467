"""Soak test: mixed traffic from many clients against one real ``skillbank serve``.

The server (a subprocess, as in ``bench/registry.py``) runs on a fresh SQLite database by
default, on ``--database-url`` if given (migrated first), or on a fresh PostgreSQL database
created for the run with ``--postgres`` (on ``SKILLBANK_TEST_POSTGRES_URL``'s server). Three
grid-world skills solved by value iteration are registered, then ``--clients`` concurrent
clients send, for ``--duration`` seconds, a mix of

* reads: ``GET /skills``, ``GET /skills/{name}``, ``GET /skills/{name}/versions/latest``, the
  bundle download, ``GET /compositions/{id}``;
* registrations: a new version of one of the three skills;
* compositions: ``POST /compositions`` with a formula over the three skills (queued as jobs,
  which the server's workers run meanwhile).

It prints the throughput, p50/p99 latency and answers per kind, the server's resident memory
sampled every few seconds (the series, and the mean of the first minute against the last), and
the jobs' outcome. It exits non-zero on any 5xx or transport error, or when the memory of the
last minute exceeds the first by more than ``--rss-growth-mib``.

Run: ``PYTHONPATH=. .venv/bin/python bench/soak.py [--duration 180] [--clients 16] [--postgres]``
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import random
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from registry import Server, create_pg_database, drop_pg_database, rss_kib

from skillbank.skills.bundle import save_bundle

V1 = "/api/v1"
SKILLS = {"reach_r": "F r", "reach_g": "F g", "reach_b": "F b"}
FORMULAS = [
    "reach_r & reach_g",
    "reach_g | reach_b",
    "reach_r & (reach_g | reach_b)",
    "reach_b & reach_r & reach_g",
    "(reach_r | reach_g) & reach_b",
]
#: Share of each kind of request in the mix.
MIX = {
    "list": 0.18,
    "skill": 0.18,
    "version": 0.18,
    "download": 0.18,
    "composition": 0.08,
    "register": 0.10,
    "compose": 0.10,
}


@dataclass
class Tally:
    """Latencies and answers per kind of request."""

    latencies: dict[str, list[float]] = field(default_factory=lambda: collections.defaultdict(list))
    statuses: dict[str, collections.Counter[int]] = field(
        default_factory=lambda: collections.defaultdict(collections.Counter)
    )
    transport_errors: collections.Counter[str] = field(default_factory=collections.Counter)
    compositions: list[str] = field(default_factory=list)

    def record(self, kind: str, seconds: float, status: int) -> None:
        self.latencies[kind].append(seconds)
        self.statuses[kind][status] += 1


class RssSeries:
    """The server's resident memory, sampled every ``every`` seconds (MiB, with the time)."""

    def __init__(self, pid: int, every: float) -> None:
        self.pid, self.every = pid, every
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._start = time.monotonic()

    def _run(self) -> None:
        while True:
            self.samples.append((time.monotonic() - self._start, rss_kib(self.pid) / 1024))
            if self._stop.wait(self.every):
                return

    def __enter__(self) -> RssSeries:
        self._start = time.monotonic()
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def window_mean(self, start: float, stop: float) -> float:
        values = [mib for t, mib in self.samples if start <= t < stop]
        return statistics.fmean(values) if values else float("nan")


def solved_bundles(work: Path) -> dict[str, Path]:
    """The three grid skills, solved exactly by value iteration, as bundle zips."""
    from skillbank.skills.config import ValueIterationConfig
    from skillbank.skills.skill import to_bundle, train_skill

    config = ValueIterationConfig(discount=0.95, tol=1e-6, eval_episodes=4)
    paths = {}
    for name, spec in SKILLS.items():
        paths[name] = work / f"{name}.zip"
        trained = train_skill("skillbank/GridWorld-v0", spec, config)
        save_bundle(to_bundle(trained, name), paths[name])
    return paths


async def client_loop(
    http: httpx.AsyncClient,
    bundles: dict[str, bytes],
    tally: Tally,
    deadline: float,
    rng: random.Random,
    only: frozenset[str] = frozenset(),
) -> None:
    """One client: requests drawn from :data:`MIX` (restricted to ``only``) until ``deadline``."""
    kinds = [k for k in MIX if not only or k in only]
    weights = [MIX[k] for k in kinds]
    while time.monotonic() < deadline:
        kind = rng.choices(kinds, weights)[0]
        name = rng.choice(list(SKILLS))
        if kind == "composition" and not tally.compositions:
            kind = "skill"
        start = time.perf_counter()
        try:
            if kind == "list":
                answer = await http.get(f"{V1}/skills")
            elif kind == "skill":
                answer = await http.get(f"{V1}/skills/{name}")
            elif kind == "version":
                answer = await http.get(f"{V1}/skills/{name}/versions/latest")
            elif kind == "download":
                answer = await http.get(f"{V1}/skills/{name}/versions/latest/bundle")
            elif kind == "composition":
                answer = await http.get(f"{V1}/compositions/{rng.choice(tally.compositions)}")
            elif kind == "register":
                files = {"bundle": (f"{name}.zip", bundles[name])}
                answer = await http.post(f"{V1}/skills", files=files)
            else:
                answer = await http.post(
                    f"{V1}/compositions", json={"formula": rng.choice(FORMULAS)}
                )
                if answer.status_code in (200, 202):
                    tally.compositions.append(str(answer.json()["composition"]["id"]))
        except httpx.TransportError as exc:
            tally.transport_errors[f"{kind}: {type(exc).__name__}"] += 1
            continue
        tally.record(kind, time.perf_counter() - start, answer.status_code)


async def soak(url: str, token: str, bundles: dict[str, bytes], args: argparse.Namespace) -> Tally:
    """Run the clients for ``args.duration`` seconds."""
    tally = Tally()
    limits = httpx.Limits(max_connections=args.clients, max_keepalive_connections=args.clients)
    headers = {"Authorization": f"Bearer {token}"}
    async with httpx.AsyncClient(base_url=url, headers=headers, limits=limits, timeout=120) as http:
        deadline = time.monotonic() + args.duration
        rngs = [random.Random(args.seed * 1000 + i) for i in range(args.clients)]
        only = frozenset(args.only.split(",")) if args.only else frozenset()
        await asyncio.gather(*(client_loop(http, bundles, tally, deadline, r, only) for r in rngs))
    return tally


def jobs_outcome(url: str, token: str) -> collections.Counter[str]:
    """Jobs by status at the end of the run."""
    outcome: collections.Counter[str] = collections.Counter()
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}) as http:
        offset = 0
        while True:
            page = http.get(f"{V1}/jobs", params={"offset": offset, "limit": 200}).json()
            outcome.update(job["status"] for job in page["data"])
            offset += len(page["data"])
            if len(page["data"]) < 200:
                return outcome


def _ms(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return 1e3 * ordered[min(len(ordered) - 1, int(q * (len(ordered) - 1)))]


def report(tally: Tally, rss: RssSeries, duration: float, args: argparse.Namespace) -> int:
    """Print the figures; the exit status (non-zero on 5xx, transport errors, memory growth)."""
    total = sum(len(v) for v in tally.latencies.values())
    print(f"\n{total} requests in {duration:.0f} s: {total / duration:.1f} requests/s")
    print(f"{'kind':12s} {'count':>7s} {'req/s':>7s} {'p50 ms':>8s} {'p99 ms':>8s}  answers")
    for kind in MIX:
        values = tally.latencies.get(kind, [])
        if not values:
            continue
        answers = ", ".join(f"{s}: {n}" for s, n in sorted(tally.statuses[kind].items()))
        print(
            f"{kind:12s} {len(values):7d} {len(values) / duration:7.1f} "
            f"{_ms(values, 0.5):8.1f} {_ms(values, 0.99):8.1f}  {answers}"
        )
    server_errors = sum(n for c in tally.statuses.values() for s, n in c.items() if s >= 500)
    transport = sum(tally.transport_errors.values())
    print(f"5xx answers: {server_errors}; transport errors: {transport}")
    for what, n in sorted(tally.transport_errors.items()):
        print(f"  {what}: {n}")
    print(f"\nserver RSS (MiB) every ~{args.rss_every:.0f} s:")
    line = [f"{t:5.0f}s {mib:6.1f}" for t, mib in rss.samples]
    for i in range(0, len(line), 6):
        print("  " + "   ".join(line[i : i + 6]))
    window = min(60.0, duration / 2)
    first = rss.window_mean(0, window)
    last = rss.window_mean(duration - window, duration + 1)
    growth = last - first
    flag = growth > args.rss_growth_mib
    print(
        f"mean RSS first {window:.0f} s: {first:.1f} MiB, last {window:.0f} s: {last:.1f} MiB, "
        f"growth {growth:+.1f} MiB{'  <-- GROWTH' if flag else ''}"
    )
    failed = server_errors > 0 or transport > 0 or flag
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """Start the server, register the skills, soak it, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=180.0, help="seconds of traffic")
    parser.add_argument("--clients", type=int, default=16, help="concurrent clients")
    parser.add_argument("--database-url", help="an existing database (migrated first)")
    parser.add_argument("--postgres", action="store_true", help="a fresh PostgreSQL database")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", help=f"comma-separated kinds to send, of {','.join(MIX)}")
    parser.add_argument("--rss-every", type=float, default=5.0, help="seconds between samples")
    parser.add_argument("--rss-growth-mib", type=float, default=64.0, help="growth flagged")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="skillbank-soak-") as tmp:
        work = Path(tmp)
        pg_name = None
        if args.postgres:
            pg = create_pg_database()
            if pg is None:
                return 2
            pg_name, url = pg
        else:
            url = args.database_url or f"sqlite:///{work / 'soak.db'}"
        print(f"database: {url.split('@')[-1]}; {args.clients} clients, {args.duration:.0f} s")
        bundles = {name: path.read_bytes() for name, path in solved_bundles(work).items()}
        server = Server(url, 4 * 1024 * 1024)
        try:
            with httpx.Client(base_url=server.url) as http:
                for name, data in bundles.items():
                    answer = http.post(
                        f"{V1}/skills",
                        files={"bundle": (f"{name}.zip", data)},
                        headers={"Authorization": f"Bearer {server.token}"},
                    )
                    answer.raise_for_status()
            with RssSeries(server.proc.pid, args.rss_every) as rss:
                start = time.monotonic()
                tally = asyncio.run(soak(server.url, server.token, bundles, args))
                duration = time.monotonic() - start
            status = report(tally, rss, duration, args)
            jobs = jobs_outcome(server.url, server.token)
            print("jobs: " + ", ".join(f"{s}: {n}" for s, n in sorted(jobs.items())))
            if server.proc.poll() is not None:
                print("the server exited")
                status = 1
        finally:
            server.stop()
            if pg_name is not None:
                drop_pg_database(pg_name)
    return status


if __name__ == "__main__":
    sys.exit(main())
