"""What finding skills by meaning costs on large registries.

* ``equivalent_to``: 10,000 skill versions of the grid world (inserted in bulk: their FSPA
  documents and fingerprints computed as admission computes them, the rows written directly),
  then ``GET /skills?world=grid&equivalent_to=SPEC`` through the API (TestClient, in process)
  and :func:`skillbank.registry.meaning.search` directly, for specs that match and specs
  that do not (rewritten so that no text matches): p50 and p95.
* compose by spec: 1,000 skill versions, then the skills for a spec of 5 top-level conjuncts
  found (:func:`skillbank.registry.spec_catalog.plan_by_spec`: the split, the lookup of every group
  of conjuncts, the exact confirmations, the choice and the product check).

    python bench/meaning.py                       # SQLite in a temporary directory
    python bench/meaning.py --versions 2000 --database-url postgresql+psycopg://...
"""

from __future__ import annotations

import argparse
import itertools
import math
import random
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from skillbank.automata import to_fspa
from skillbank.automata.language import fingerprint_of
from skillbank.registry import Database, Registry, meaning, migrate, spec_catalog
from skillbank.registry.blobs import insert_ignore
from skillbank.registry.models import SkillRow, VersionPredicateRow, VersionRow, WorldRow, utcnow
from skillbank.sim import world_signature
from skillbank.spec import Atom, atoms, parse

WORLD = "skillbank/GridWorld-v0"
PREDICATES = ["r", "g", "b", *(f"x < {k}" for k in range(1, 8)), *(f"y < {k}" for k in range(1, 9))]
TEMPLATES = [
    "F {a} & F {b}",
    "F({a} & F {b})",
    "{a} U {b}",
    "G !{a} & F {b}",
    "F {a} | F {b}",
    "F({a} & X {b})",
    "(F {a} & F {b}) | G !{c}",
    "F {a} & F {b} & F {c}",
]


def _wrap(p: str) -> str:
    return p if p.isalpha() else f"({p})"


def specs(n: int, seed: int = 0, templates: Sequence[str] = TEMPLATES) -> list[str]:
    """``n`` distinct specs over the grid's predicates and comparisons, from ``templates``."""
    rng = random.Random(seed)
    out: dict[str, None] = {}
    while len(out) < n:
        a, b, c = (_wrap(p) for p in rng.sample(PREDICATES, 3))
        out.setdefault(rng.choice(templates).format(a=a, b=b, c=c), None)
    return list(out)


def rewrite(text: str) -> str:
    """The same language written otherwise: the operands of a top-level ``&`` or ``|``
    swapped, else the formula negated twice."""
    from skillbank.spec import ast

    f = parse(text, world_signature(WORLD))
    if isinstance(f, ast.And):
        return str(ast.And(f.right, f.left))
    if isinstance(f, ast.Or):
        return str(ast.Or(f.right, f.left))
    return f"!!({text})"


def bulk_register(registry: Registry, texts: list[str], copies: int) -> float:
    """Insert ``copies`` versions (of distinct skills) per spec; seconds taken."""
    start = time.perf_counter()
    sig = world_signature(WORLD)
    now = utcnow()
    with registry.session(write=True) as s:
        insert_ignore(s, WorldRow, {"id": WORLD, "signature": sig.to_dict(), "created_at": now})
        skill_rows, version_rows, predicate_rows = [], [], []
        i = 0
        for text in texts:
            formula = parse(text, sig)
            fspa = to_fspa(formula, sig)
            doc, fp = fspa.to_json(), fingerprint_of(fspa)
            names = sorted({a.name for a in atoms(formula) if isinstance(a, Atom)})
            for _ in range(copies):
                i += 1
                skill_rows.append({"id": i, "name": f"s{i}", "next_version": 2, "created_at": now})
                version_rows.append(
                    {
                        "id": i, "skill_id": i, "version": 1, "version_label": "bench",
                        "spec_text": text, "canonical_spec": str(formula), "fspa": doc,
                        "world_id": WORLD, "observation_space": {}, "action_space": {},
                        "algorithm": "tabular_q", "config": {}, "discount": 0.95,
                        "reward_mode": "indicator", "critic_kind": "tabular", "critic_arch": {},
                        "actor_kind": None, "actor_arch": None, "training_record": {},
                        "bundle_sha256": f"{i:064x}", "bundle_size": 1, "created_at": now,
                        "created_by": "bench", "archived": False, "fingerprint": fp,
                    }
                )  # fmt: skip
                predicate_rows.extend({"version_id": i, "predicate": p} for p in names)
        for table, rows in (
            (SkillRow, skill_rows),
            (VersionRow, version_rows),
            (VersionPredicateRow, predicate_rows),
        ):
            for k in range(0, len(rows), 1000):
                s.execute(sa.insert(table), rows[k : k + 1000])
    return time.perf_counter() - start


def timed(fn: Callable[[], Any], runs: int) -> list[float]:
    out = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        out.append(1000 * (time.perf_counter() - start))
    return out


def figures(label: str, ms: list[float]) -> None:
    ordered = sorted(ms)
    p95 = ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]
    print(
        f"  {label:<46} p50 {statistics.median(ms):8.2f} ms   p95 {p95:8.2f} ms   "
        f"(n={len(ms)}, first {ms[0]:.2f} ms)"
    )


def registry_on(url: str | None, tmp: Path, name: str) -> Registry:
    db = Database(url or f"sqlite:///{tmp / name}.db")
    migrate.upgrade(db)
    return Registry(db)


def bench_equivalent_to(url: str | None, tmp: Path, versions: int, queries: int) -> None:
    from fastapi.testclient import TestClient

    from skillbank.api import create_app
    from skillbank.config import Settings

    copies = 5
    texts = specs(versions // copies)
    registry = registry_on(url, tmp, "equivalent")
    took = bulk_register(registry, texts, copies)
    count = versions // copies * copies
    print(f"equivalent_to over {count} versions ({len(texts)} specs x {copies}; bulk {took:.1f} s)")
    rng = random.Random(1)
    hits = rng.sample(texts, queries)
    # the same languages written otherwise (conjuncts swapped, or negated twice)
    swapped = [rewrite(t) for t in hits]
    misses = [f"F({t}) & X X b" for t in hits]
    meaning.CACHE.clear()
    results = [meaning.search(registry, "grid", equivalent_to=t) for t in swapped]
    assert all(r.matches for r in results), "every rewritten spec finds its skills"
    figures("search(), a rewrite of a stored spec", timed_each(registry, swapped))
    figures("search(), no stored skill", timed_each(registry, misses))
    settings = Settings(database_url=str(registry.db.url.render_as_string(hide_password=False)))
    app = create_app(settings, registry)
    with TestClient(app) as client:

        def get(text: str) -> None:
            answer = client.get("/api/v1/skills", params={"world": "grid", "equivalent_to": text})
            if answer.status_code != 200:
                raise RuntimeError(answer.text)

        figures("GET /skills?equivalent_to=, a rewrite", [timed_one(get, t) for t in swapped])
        figures("GET /skills?equivalent_to=, no stored skill", [timed_one(get, t) for t in misses])
    registry.db.dispose()


def timed_one(fn: Callable[[str], Any], text: str) -> float:
    start = time.perf_counter()
    fn(text)
    return 1000 * (time.perf_counter() - start)


def timed_each(registry: Registry, texts: list[str]) -> list[float]:
    return [
        timed_one(lambda t: meaning.search(registry, "grid", equivalent_to=t), t) for t in texts
    ]


def bench_compose_by_spec(url: str | None, tmp: Path, versions: int, runs: int) -> None:
    registry = registry_on(url, tmp, "compose")
    goal = ["r", "g", "b", "(x < 1)", "(y < 1)"]
    # skills for single conjuncts and pairs of them, among unrelated ones
    useful = [f"F {a}" for a in goal[2:]] + [
        f"F {a} & F {b}" for a, b in itertools.combinations(goal[:2], 2)
    ]
    texts = useful + [t for t in specs(versions) if t not in useful][: versions - len(useful)]
    took = bulk_register(registry, texts, 1)
    spec = " & ".join(f"F {a}" for a in goal)
    print(f"compose by spec over {len(texts)} versions (bulk {took:.1f} s): {spec!r}")
    meaning.CACHE.clear()
    plan = spec_catalog.plan_by_spec(registry, spec, "grid")
    print(f"  chosen: {plan.query}  (proof: {plan.proof.to_dict()})")

    def cold() -> None:
        meaning.CACHE.clear()
        spec_catalog.plan_by_spec(registry, spec, "grid")

    figures("plan_by_spec, cold cache", timed(cold, runs))
    figures(
        "plan_by_spec, warm cache",
        timed(lambda: spec_catalog.plan_by_spec(registry, spec, "grid"), runs),
    )
    registry.db.dispose()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--versions", type=int, default=10_000, help="for equivalent_to")
    parser.add_argument("--compose-versions", type=int, default=1_000)
    parser.add_argument("--queries", type=int, default=50)
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--database-url", help="an empty database (default: SQLite in a tmp dir)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bench_equivalent_to(args.database_url, Path(tmp), args.versions, args.queries)
        if args.database_url is None:
            bench_compose_by_spec(None, Path(tmp), args.compose_versions, args.runs)


if __name__ == "__main__":
    main()
