"""What the residual index costs to ask, beside the fingerprint lookup it extends.

A registry of ``--versions`` grid-world skill versions (default 2,000; inserted in bulk: their
FSPA documents, language fingerprints and residual rows computed as admission computes them,
the rows written directly), then, in the same run and interleaved, for specs drawn from the
stored ones:

* :meth:`RegistryCatalog.equivalent` with the spec's language fingerprint (today's lookup);
* :meth:`RegistryCatalog.residuals` with the residual fingerprint of the spec's initial state
  (the same question asked of the residual index: the versions with a state that behaves as
  the spec's start);
* the same with the residual fingerprints of the spec's states that
  still have work to do (neither final nor the trap): what composition along the spec's
  automaton asks;
* the same with every state's residual fingerprint (final and trap states included: their
  residuals, ``true`` and ``false``, are shared by most stored versions).

On PostgreSQL the tables are analysed after the bulk insert, as autovacuum analyses a live
registry's. Each figure is the median (and p95) of ``--calls`` calls, in a shuffled order
each round, the language cache warm (both lookups build the same candidates), with the rows
each returned.

    python bench/residuals.py                                  # SQLite in a temporary directory
    python bench/residuals.py --database-url postgresql+psycopg://postgres@127.0.0.1:5432/db
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import sqlalchemy as sa

from skillbank.automata import to_fspa
from skillbank.automata.language import fingerprint, language_of
from skillbank.automata.residual import state_residuals
from skillbank.registry import Database, Registry, meaning, migrate
from skillbank.registry.blobs import insert_ignore
from skillbank.registry.models import SkillRow, VersionPredicateRow, VersionRow, WorldRow, utcnow
from skillbank.registry.residual_models import VersionResidualRow
from skillbank.registry.spec_catalog import RegistryCatalog
from skillbank.sim import world_signature
from skillbank.spec import Atom, atoms, parse

sys.path.insert(0, str(Path(__file__).resolve().parent))
import meaning as meaning_bench

WORLD = "skillbank/GridWorld-v0"
# the spec generator of bench/meaning.py, with one more template: a three-visit sequence
TEMPLATES = [*meaning_bench.TEMPLATES[:2], "F({a} & F({b} & F {c}))", *meaning_bench.TEMPLATES[2:]]


def specs(n: int, seed: int = 0) -> list[str]:
    """``n`` distinct specs over the grid's predicates and comparisons."""
    return meaning_bench.specs(n, seed, TEMPLATES)


def _version_row(i: int, text: str, canonical: str, doc: Any, fp: str) -> dict[str, Any]:
    now = utcnow()
    return {
        "id": i, "skill_id": i, "version": 1, "version_label": "bench", "spec_text": text,
        "canonical_spec": canonical, "fspa": doc, "world_id": WORLD, "observation_space": {},
        "action_space": {}, "algorithm": "tabular_q", "config": {}, "discount": 0.95,
        "reward_mode": "indicator", "critic_kind": "tabular", "critic_arch": {},
        "actor_kind": None, "actor_arch": None, "training_record": {},
        "bundle_sha256": f"{i:064x}", "bundle_size": 1, "created_at": now,
        "created_by": "bench", "archived": False, "fingerprint": fp,
        "world_fingerprint": "0" * 64, "world_package_versions": {}, "world_warnings": [],
    }  # fmt: skip


def bulk_register(registry: Registry, texts: list[str]) -> float:
    """One version (of its own skill) per spec, with its residual rows; seconds taken."""
    start = time.perf_counter()
    sig = world_signature(WORLD)
    rows: dict[Any, list[dict[str, Any]]] = {
        SkillRow: [],
        VersionRow: [],
        VersionPredicateRow: [],
        VersionResidualRow: [],
    }
    for i, text in enumerate(texts, start=1):
        formula = parse(text, sig)
        fspa = to_fspa(formula, sig)
        lang = language_of(fspa)
        names = sorted({a.name for a in atoms(formula) if isinstance(a, Atom)})
        rows[SkillRow].append({"id": i, "name": f"s{i}", "next_version": 2, "created_at": utcnow()})
        rows[VersionRow].append(
            _version_row(i, text, str(formula), fspa.to_json(), fingerprint(lang))
        )
        rows[VersionPredicateRow].extend({"version_id": i, "predicate": p} for p in names)
        rows[VersionResidualRow].extend(
            {"version_id": i, "state": q, "fingerprint": fp, "accepting": acc}
            for q, (fp, acc) in enumerate(state_residuals(lang))
        )
    with registry.session(write=True) as s:
        definition = {"id": WORLD}
        insert_ignore(
            s,
            WorldRow,
            {
                "id": WORLD, "signature": sig.to_dict(), "created_at": utcnow(),
                "definition": definition, "world_fingerprint": "0" * 64, "package_versions": {},
            },
        )  # fmt: skip
        for table, values in rows.items():
            for k in range(0, len(values), 1000):
                s.execute(sa.insert(table), values[k : k + 1000])
    return time.perf_counter() - start


def asked(text: str) -> tuple[str, list[str], list[str]]:
    """A spec's language fingerprint, its working states' residual fingerprints, all of its
    states' residual fingerprints."""
    sig = world_signature(WORLD)
    fspa = to_fspa(parse(text, sig), sig)
    lang = language_of(fspa)
    residuals = [fp for fp, _ in state_residuals(lang)]
    working = [fp for q, fp in enumerate(residuals) if not fspa.is_terminal(q)]
    return fingerprint(lang), working, residuals


def figures(label: str, ms: list[float], rows: list[int]) -> float:
    ordered = sorted(ms)
    p95 = ordered[min(len(ordered) - 1, math.ceil(0.95 * len(ordered)) - 1)]
    p50 = statistics.median(ms)
    print(
        f"  {label:<44} p50 {p50:7.3f} ms   p95 {p95:7.3f} ms   "
        f"rows p50 {statistics.median(rows):6.0f}   (n={len(ms)})"
    )
    return p50


def run(url: str | None, tmp: Path, versions: int, calls: int) -> None:
    db = Database(url or f"sqlite:///{tmp / 'residuals.db'}")
    migrate.upgrade(db)
    registry = Registry(db)
    texts = specs(versions)
    took = bulk_register(registry, texts)
    if db.engine.dialect.name == "postgresql":
        # what autovacuum does to a live registry's tables: without statistics the planner
        # takes the world's 2,000 versions for a handful, for either lookup
        with db.engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
            conn.execute(sa.text("ANALYZE"))
    with registry.session() as s:
        n_rows = s.execute(sa.select(sa.func.count()).select_from(VersionResidualRow)).scalar_one()
    print(
        f"{len(texts)} versions, {n_rows} residual rows on {db.engine.dialect.name} "
        f"(bulk {took:.1f} s); {calls} calls each, interleaved"
    )
    catalog = RegistryCatalog(registry, WORLD)
    rng = random.Random(1)
    questions = [asked(t) for t in rng.sample(texts, min(50, len(texts)))]
    lookups: dict[str, Callable[[tuple[str, list[str], list[str]]], dict[str, Any]]] = {
        "equivalent(language fingerprint)": lambda q: catalog.equivalent([q[0]]),
        "residuals(the initial state's fingerprint)": lambda q: catalog.residuals(q[2][:1]),
        "residuals(working states' fingerprints)": lambda q: catalog.residuals(q[1]),
        "residuals(every state's fingerprint)": lambda q: catalog.residuals(q[2]),
    }
    meaning.CACHE.clear()
    for q in questions:  # warm the language cache for every candidate the lookups return
        for lookup in lookups.values():
            lookup(q)
    ms: dict[str, list[float]] = {k: [] for k in lookups}
    rows: dict[str, list[int]] = {k: [] for k in lookups}
    order = list(lookups.items())
    for i in range(calls):
        q = questions[i % len(questions)]
        rng.shuffle(order)  # none always runs right after the largest answer is dropped
        for label, lookup in order:
            start = time.perf_counter()
            found = lookup(q)
            ms[label].append(1000 * (time.perf_counter() - start))
            rows[label].append(sum(len(v) for v in found.values()))
    base = figures(
        "equivalent(language fingerprint)", ms[next(iter(lookups))], rows[next(iter(lookups))]
    )
    for label in list(lookups)[1:]:
        p50 = figures(label, ms[label], rows[label])
        print(f"    {p50 / base:.2f}x the fingerprint lookup")
    db.dispose()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--versions", type=int, default=2000)
    parser.add_argument("--calls", type=int, default=500)
    parser.add_argument("--database-url", help="an empty database (default: SQLite in a tmp dir)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run(args.database_url, Path(tmp), args.versions, args.calls)


if __name__ == "__main__":
    main()
