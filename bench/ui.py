"""UI benchmark: server-side time of each page on the grid demo's registry, and of the skills
list with 10,000 skills registered.

The demo's registry is built as ``make demo`` builds it (``phi1 = F r & F g`` and ``phi2 = F b``
trained by the demo's tabular Q-learning configs, registered, ``phi1 & phi2`` composed by max
and validated on 200 episodes, ``phi1`` validated) in an app on SQLite. Each page is requested
``--repeats`` times through a TestClient; the time is taken inside the app (an ASGI wrapper
from the request's arrival to its last body byte), so the figures are the server's. The first
request of a page (which draws its SVG) is shown apart from the p50 of the others. The API's
JSON reads of the same data are measured the same way, as the baseline. Then 10,000 copies of
``phi2`` are inserted in bulk and the list is timed on its first, a middle and its last page.

Run: ``.venv/bin/python bench/ui.py [--repeats 50] [--skills 10000]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Awaitable, Callable, MutableMapping
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "ui"))

from fastapi.testclient import TestClient
from ui_bulk import clone_skills

from skillbank.api import create_app
from skillbank.config import Settings
from skillbank.registry import tokens

Scope = MutableMapping[str, Any]
ASGI = Callable[[Scope, Callable[[], Awaitable[Any]], Callable[[Any], Awaitable[None]]], Any]


class Timed:
    """An ASGI wrapper recording, per request, the seconds from arrival to the last body byte."""

    def __init__(self, app: ASGI) -> None:
        self.app = app
        self.last = 0.0

    async def __call__(self, scope: Scope, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()

        async def timed_send(message: Any) -> None:
            await send(message)
            if message["type"] == "http.response.body" and not message.get("more_body"):
                self.last = time.perf_counter() - start

        await self.app(scope, receive, timed_send)


def build_demo(client: TestClient, token: str, out: Path, episodes: int) -> str:
    """The demo's registry through the API; the id of ``phi1 & phi2`` (max)."""
    from skillbank.demo.grid import GRID
    from skillbank.skills.bundle import save_bundle
    from skillbank.skills.skill import to_bundle, train_skill

    auth = {"Authorization": f"Bearer {token}"}
    for name, trained in GRID.skills.items():
        assert trained is not None
        spec, config = trained
        path = out / f"{name}.zip"
        save_bundle(to_bundle(train_skill(GRID.world, spec, config), name, "demo"), path)
        with path.open("rb") as f:
            assert client.post("/api/v1/skills", files={"bundle": f}, headers=auth).is_success
    answer = client.post(
        "/api/v1/compositions",
        json={"formula": "phi1 & phi2", "method": "max", "validate": {"episodes": episodes}},
        headers=auth,
    ).json()
    validation = client.post(
        "/api/v1/validations", json={"skill": "phi1", "episodes": episodes}, headers=auth
    ).json()
    cid = answer["composition"]["id"]
    jobs = [answer["job"]["id"], validation["job"]["id"]]
    while jobs:
        status = client.get(f"/api/v1/jobs/{jobs[0]}").json()["status"]
        if status == "failed":
            raise RuntimeError(f"job {jobs[0]} failed")
        if status == "succeeded":
            jobs.pop(0)
            if not jobs:
                composed = client.get(f"/api/v1/compositions/{cid}").json()
                jobs = [
                    v["job"]["id"] for v in composed["validations"] if v["status"] != "succeeded"
                ]
            continue
        time.sleep(0.1)
    return cid


def measure(client: TestClient, timed: Timed, path: str, repeats: int) -> dict[str, float]:
    """First-request time, p50 and p90 of ``repeats`` more (ms), and the answer's size."""
    first = client.get(path)
    assert first.status_code < 500, (path, first.status_code)
    cold = timed.last
    times = []
    for _ in range(repeats):
        client.get(path)
        times.append(timed.last)
    times.sort()
    return {
        "first": 1000 * cold,
        "p50": 1000 * statistics.median(times),
        "p90": 1000 * times[int(0.9 * (len(times) - 1))],
        "kib": len(first.content) / 1024,
        "status": float(first.status_code),
    }


def table(rows: list[tuple[str, dict[str, float]]]) -> None:
    print(f"| {'request':<58} | status | first ms | p50 ms | p90 ms | KiB |")
    print(f"|{'-' * 60}|--------|----------|--------|--------|-----|")
    for path, m in rows:
        print(
            f"| {path:<58} | {m['status']:.0f} | {m['first']:.1f} | {m['p50']:.1f} | "
            f"{m['p90']:.1f} | {m['kib']:.0f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--skills", type=int, default=10_000)
    parser.add_argument("--episodes", type=int, default=200)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(
            database_url=f"sqlite:///{tmp}/registry.db", workers=1, temp_dir=f"{tmp}/t"
        )
        app = create_app(settings)
        timed = Timed(app)
        secret, _ = tokens.create_token(app.state.registry.db, ["read", "write"], "bench")
        with TestClient(timed) as client:  # type: ignore[arg-type]
            start = time.perf_counter()
            cid = build_demo(client, secret, Path(tmp), args.episodes)
            print(f"demo registry built in {time.perf_counter() - start:.1f} s\n")
            pages = [
                "/",
                "/skills/phi1",
                "/skills/phi2/versions/1",
                "/compose",
                "/ui/check?formula=phi1%20%26%20phi2",
                "/compositions",
                f"/compositions/{cid}",
                "/jobs",
                "/skills/phi3 (404 page)",
            ]
            api = [
                "/api/v1/skills",
                "/api/v1/skills/phi1/versions/1",
                f"/api/v1/compositions/{cid}",
                "/api/v1/jobs",
            ]
            print(f"pages on the demo's registry ({args.repeats} requests each, server side):")
            table([(p, measure(client, timed, p.split(" ")[0], args.repeats)) for p in pages])
            print("\nbaseline, the API's JSON of the same data:")
            table([(p, measure(client, timed, p, args.repeats)) for p in api])
            start = time.perf_counter()
            clone_skills(app.state.registry, "phi2", "many_", args.skills)
            print(f"\n{args.skills} skills inserted in {time.perf_counter() - start:.1f} s")
            n = args.skills + 2
            last = (n - 1) // 50 * 50
            lists = [
                "/",
                f"/?offset={n // 2}",
                f"/?offset={last}",
                "/?prefix=many_0999",
                "/?predicate=b&offset=5000",
                "/api/v1/skills",
                f"/api/v1/skills?offset={last}",
            ]
            print(f"the list with {n} skills (50 a page):")
            table([(p, measure(client, timed, p, args.repeats)) for p in lists])
        app.state.registry.db.dispose()


if __name__ == "__main__":
    main()
