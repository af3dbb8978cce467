"""The list and search routes at scale: ``GET /api/v1/skills`` filtered, beside a detail read.

A real ``skillbank serve`` (one process) on a registry of ``--search-skills`` skills (10,000 by
default): one bundle is registered through the API, then its version row is copied into every
other skill by bulk inserts (registering 10,000 bundles one by one would take hours here and
measures nothing of the search), with skill tags (``team=t0..t19``, ``stage=s0..s2``), a
version tag on one skill in ten (``reviewed=yes``), five creators, ten language fingerprints
and creation times one minute apart. Then, on the same server in the same run:

* ``GET /api/v1/skills/{name}`` (the detail read: the baseline);
* ``GET /api/v1/skills`` (the first page, default size 50, no filter);
* filtered searches at the default page size: by tag and world (500 matches), by two tags
  and a creator (about 33), by language fingerprint and creation time, by text (``q``).

Each is loaded by :class:`registry.LoadGenerator` on ``--search-clients`` connections (one by
default: a request's own latency, not a queue's) and reports p50/p99 and the server's CPU
time per request, with the ratios to the detail read. Targets: a filtered search's p50 under
20 ms and its server CPU under 3x a detail read's. Then the same reads in process (the app
called as ASGI by this process, ``--requests`` each: no HTTP, no generator), CPU and p50 per
request: figures that a loaded machine disturbs less.

Run: ``.venv/bin/python bench/registry.py --search-only [--search-skills 10000]``
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

import httpx
import sqlalchemy as sa

from skillbank.api import create_app
from skillbank.client import Client
from skillbank.config import Settings

P50_TARGET_MS = 20.0
CPU_TARGET_RATIO = 3.0
_BATCH = 2000


def _rows(meta: sa.MetaData, conn: sa.Connection, table: str, **where: Any) -> list[dict[str, Any]]:
    t = meta.tables[table]
    query = sa.select(t).where(*(t.c[k] == v for k, v in where.items()))
    return [dict(r._mapping) for r in conn.execute(query)]


def _insert(conn: sa.Connection, table: sa.Table, rows: list[dict[str, Any]]) -> None:
    for start in range(0, len(rows), _BATCH):
        conn.execute(table.insert(), rows[start : start + _BATCH])


def seed(database_url: str, n: int) -> dict[str, Any]:
    """Copy the one registered skill (``reach_b``) into ``n - 1`` others, with tags; what the
    searches ask for (a fingerprint, a creation time)."""
    engine = sa.create_engine(database_url)
    meta = sa.MetaData()
    meta.reflect(engine)
    start = time.perf_counter()
    with engine.begin() as conn:
        (skill,) = _rows(meta, conn, "skills", name="reach_b")
        (version,) = _rows(meta, conn, "skill_versions", skill_id=skill["id"])
        artifacts = _rows(meta, conn, "version_artifacts", version_id=version["id"])
        predicates = _rows(meta, conn, "version_predicates", version_id=version["id"])
        base = datetime(2026, 1, 1, tzinfo=UTC)
        prints = [f"{i:x}" * 64 for i in range(10)]
        skills, versions, links, uses, tags, vtags = [], [], [], [], [], []
        for i in range(1, n):
            sid = vid = 100_000 + i
            when = base + timedelta(minutes=i)
            skills.append({**skill, "id": sid, "name": f"skill_{i:05d}", "created_at": when})
            versions.append(
                {
                    **version,
                    "id": vid,
                    "skill_id": sid,
                    "created_at": when,
                    "created_by": f"creator{i % 5}",
                    "fingerprint": prints[i % 10],
                    "spec_text": "F b" if i % 2 else "F r & F g",
                }
            )
            links += [{**a, "version_id": vid} for a in artifacts]
            uses += [{**p, "version_id": vid} for p in predicates]
            tags += [
                {"skill_id": sid, "key": "team", "value": f"t{i % 20}"},
                {"skill_id": sid, "key": "stage", "value": f"s{i % 3}"},
            ]
            if i % 10 == 0:
                vtags.append({"version_id": vid, "key": "reviewed", "value": "yes"})
        for table, rows in (
            ("skills", skills),
            ("skill_versions", versions),
            ("version_artifacts", links),
            ("version_predicates", uses),
            ("skill_tags", tags),
            ("tags", vtags),
        ):
            _insert(conn, meta.tables[table], rows)
        if engine.dialect.name == "postgresql":
            for table in ("skills", "skill_versions"):
                conn.execute(
                    sa.text(
                        f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), "
                        f"(SELECT max(id) FROM {table}))"
                    )
                )
        conn.execute(sa.text("ANALYZE"))  # the planner's statistics, as a live registry has
    engine.dispose()
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "fingerprint": prints[3], "after": base + timedelta(days=3)}


def _searches(asked: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    world = "skillbank/GridWorld-v0"
    return [
        ("list, no filter", {}),
        ("tag=team=t7 & world", {"tag": "team=t7", "world": world}),
        ("2 tags & creator", {"tag": ["team=t7", "stage=s1"], "creator": "creator2"}),
        ("version tag & world", {"tag": "reviewed=yes", "world": world}),
        (
            "fingerprint & created_after",
            {"fingerprint": asked["fingerprint"], "created_after": asked["after"].isoformat()},
        ),
        ("q=skill_012 (text)", {"q": "skill_012"}),
    ]


def run_search(
    label: str,
    url: str,
    chunk: int,
    small: Path,
    gen: Any,
    plan: Any,
    args: argparse.Namespace,
    server_class: Any,
    measure_get: Any,
) -> None:
    """Seed a registry of ``args.search_skills`` skills on ``url`` and print the figures."""
    server = server_class(url, chunk, cpus=plan.server(1))
    try:
        with Client(server.url, token=server.token) as client:
            client.register_skill(small)
        asked = seed(url, args.search_skills)
        with Client(server.url) as client:
            count = client.list_skills(limit=1).count
        print(
            f"\n[{label}] {count} skills (seeded in {asked['seconds']:.1f} s), "
            f"{args.search_clients} connection(s), {plan.describe(1)}"
        )
        clients = args.search_clients
        name = f"skill_{args.search_skills // 2:05d}"
        detail = measure_get(gen, server.proc.pid, f"{server.url}/api/v1/skills/{name}", clients)
        print(_line("GET /skills/{name} (detail)", detail, None, None))
        for what, params in _searches(asked):
            query = urlencode(params, doseq=True)
            target = f"{server.url}/api/v1/skills" + (f"?{query}" if query else "")
            matched = httpx.get(target, timeout=60).raise_for_status().json()["count"]
            lat = measure_get(gen, server.proc.pid, target, clients)
            print(_line(f"GET /skills {what}", lat, detail, matched))
    finally:
        server.stop()
    print(f"  in process (the app called as ASGI here, {args.requests} requests each):")
    asyncio.run(in_process(url, name, asked, args.requests))


async def _call(app: Any, path: str, query: str) -> None:
    """One GET of ``app`` as ASGI, no HTTP; raises unless it answers 200."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "GET",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": query.encode(),
        "root_path": "",
        "headers": [(b"host", b"bench")],
        "client": ("127.0.0.1", 1),
        "server": ("127.0.0.1", 80),
    }
    status: list[int] = []

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            status.append(message["status"])

    await app(scope, receive, send)
    if status != [200]:
        raise RuntimeError(f"GET {path}?{query} answered {status}")


async def _cpu_per_request(app: Any, path: str, query: str, n: int) -> dict[str, float]:
    """CPU ms per request of this process (the route's thread pool included) and wall p50."""
    for _ in range(20):
        await _call(app, path, query)
    walls = []
    cpu = time.process_time()
    for _ in range(n):
        start = time.perf_counter()
        await _call(app, path, query)
        walls.append(time.perf_counter() - start)
    return {
        "cpu_ms": 1e3 * (time.process_time() - cpu) / n,
        "p50_ms": 1e3 * statistics.median(walls),
    }


async def in_process(url: str, name: str, asked: dict[str, Any], n: int) -> None:
    """The detail read and the searches called on the app in this process: no HTTP parsing,
    no load generator, so the figures hold on a loaded machine better than the server's
    (its HTTP layer, the same for every route, is left out of both sides of the ratio)."""
    with tempfile.TemporaryDirectory(prefix="skillbank-search-") as scratch:
        app = create_app(Settings(database_url=url, temp_dir=scratch))
        try:
            detail = await _cpu_per_request(app, f"/api/v1/skills/{name}", "", n)
            print(
                f"    {'detail':38s} p50 {detail['p50_ms']:6.2f} ms  CPU {detail['cpu_ms']:5.2f} ms"
            )
            for what, params in _searches(asked):
                got = await _cpu_per_request(
                    app, "/api/v1/skills", urlencode(params, doseq=True), n
                )
                ratio = got["cpu_ms"] / detail["cpu_ms"]
                print(
                    f"    {what:38s} p50 {got['p50_ms']:6.2f} ms  CPU {got['cpu_ms']:5.2f} ms  "
                    f"{ratio:4.2f}x detail CPU"
                )
        finally:
            app.state.registry.db.dispose()


def _line(what: str, lat: dict[str, float], base: dict[str, float] | None, n: int | None) -> str:
    line = (
        f"    {what:38s} p50 {lat['p50_ms']:6.2f} ms  p99 {lat['p99_ms']:6.2f} ms  "
        f"server CPU {lat['server_cpu_ms']:5.2f} ms/req"
    )
    if base is not None:
        ratio = lat["server_cpu_ms"] / base["server_cpu_ms"]
        ok = lat["p50_ms"] < P50_TARGET_MS and ratio < CPU_TARGET_RATIO
        line += f"  {ratio:4.2f}x detail CPU  [{n} match]  {'ok' if ok else 'OVER TARGET'}"
    return line
