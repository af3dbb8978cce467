"""The skill search's page: one statement whatever its size, and each item the skill's own
detail read (versions, archived ones, aliases, tags), on each database."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy as sa

from skillbank.registry import Registry, tags
from skillbank.registry.search import SkillFilter
from skillbank.skills.bundle import SkillBundle, save_bundle

GRID = "skillbank/GridWorld-v0"
COPIES = 60


def _rows(conn: sa.Connection, table: sa.Table, **where: Any) -> list[dict[str, Any]]:
    query = sa.select(table).where(*(table.c[k] == v for k, v in where.items()))
    return [dict(r._mapping) for r in conn.execute(query)]


def _copy_skill(registry: Registry, name: str, copies: int) -> None:
    """``copies`` more skills like ``name`` (``copy_00`` ...), with its versions, their
    artifacts, predicates, tags and aliases: inserted as rows, since registering as many
    bundles would be slow and test nothing of the search. Every third copy gets the skill tag
    ``team=nav`` in place of the original's."""
    engine = registry.db.engine
    meta = sa.MetaData()
    meta.reflect(engine)
    t = meta.tables
    with engine.begin() as conn:
        (skill,) = _rows(conn, t["skills"], name=name)
        versions = _rows(conn, t["skill_versions"], skill_id=skill["id"])
        skill_tags = _rows(conn, t["skill_tags"], skill_id=skill["id"])
        aliases = _rows(conn, t["aliases"], skill_id=skill["id"])
        top_skill = conn.execute(sa.select(sa.func.max(t["skills"].c.id))).scalar_one()
        top_version = conn.execute(sa.select(sa.func.max(t["skill_versions"].c.id))).scalar_one()
        for i in range(copies):
            sid = top_skill + 1 + i
            conn.execute(t["skills"].insert(), {**skill, "id": sid, "name": f"copy_{i:02d}"})
            new_id = {}
            for n, v in enumerate(versions):
                vid = top_version + 1 + i * len(versions) + n
                new_id[v["id"]] = vid
                conn.execute(t["skill_versions"].insert(), {**v, "id": vid, "skill_id": sid})
                for table in ("version_artifacts", "version_predicates", "tags"):
                    for row in _rows(conn, t[table], version_id=v["id"]):
                        conn.execute(t[table].insert(), {**row, "version_id": vid})
            for row in skill_tags:
                value = "nav" if row["key"] == "team" and i % 3 == 0 else row["value"]
                conn.execute(t["skill_tags"].insert(), {**row, "skill_id": sid, "value": value})
            for row in aliases:
                fields = {"skill_id": sid, "version_id": new_id[row["version_id"]]}
                conn.execute(t["aliases"].insert(), {**row, **fields})
        if engine.dialect.name == "postgresql":
            for table in ("skills", "skill_versions"):
                conn.execute(
                    sa.text(
                        f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), "
                        f"(SELECT max(id) FROM {table}))"
                    )
                )


@pytest.fixture
def catalog(
    registry: Registry, bundle_factory: Callable[..., SkillBundle], tmp_path: Path
) -> Registry:
    """``reach_b`` (three versions, the second archived, two aliases, skill and version tags)
    copied 60 times, and ``reach_r`` (one version, no tag)."""
    for seed in range(3):
        save_bundle(bundle_factory(seed=seed), tmp_path / f"b{seed}.zip")
        registry.register_bundle(tmp_path / f"b{seed}.zip")
    registry.archive_version("reach_b", 2)
    registry.set_alias("reach_b", "stable", 1)
    registry.set_alias("reach_b", "newest", 3)
    tags.set_skill_tag(registry, "reach_b", "team", "arm")
    tags.set_skill_tag(registry, "reach_b", "owner", "lab")
    tags.set_version_tag(registry, "reach_b", 3, "stage", "prod")
    save_bundle(bundle_factory("reach_r", "F r"), tmp_path / "r.zip")
    registry.register_bundle(tmp_path / "r.zip")
    _copy_skill(registry, "reach_b", COPIES)
    return registry


@pytest.fixture
def statements() -> Iterator[list[str]]:
    """The SQL statements every engine runs while the test does."""
    seen: list[str] = []

    def record(conn: Any, cursor: Any, statement: str, *_: Any) -> None:
        seen.append(statement)

    sa.event.listen(sa.Engine, "before_cursor_execute", record)
    try:
        yield seen
    finally:
        sa.event.remove(sa.Engine, "before_cursor_execute", record)


FILTERS = [
    SkillFilter(),
    SkillFilter(tags=(("team", "arm"),)),
    SkillFilter(world=GRID, tags=(("stage", "prod"), ("owner", "lab"))),
    SkillFilter(q="copy_1", predicate="b", created_after=datetime(2000, 1, 1, tzinfo=UTC)),
]


@pytest.mark.parametrize("where", FILTERS)
def test_a_page_is_one_statement_whatever_its_size(
    catalog: Registry, statements: list[str], where: SkillFilter
) -> None:
    counts = []
    for limit in (1, 5, 50, 200):
        statements.clear()
        page = catalog.list_skills(where, limit=limit)
        assert len(page.data) == min(limit, page.count)
        counts.append(len(statements))
    assert counts == [1, 1, 1, 1]


def test_every_item_of_a_page_is_the_skills_detail_read(catalog: Registry) -> None:
    page = catalog.list_skills(limit=200)
    assert page.count == COPIES + 2
    assert [s.name for s in page.data] == sorted(s.name for s in page.data)
    for skill in page.data:
        assert skill == catalog.get_skill(skill.name)
    copy = next(s for s in page.data if s.name == "copy_00")
    assert [v.version for v in copy.versions] == [1, 2, 3]
    assert [v.archived for v in copy.versions] == [False, True, False]
    assert copy.latest == 3 and copy.aliases == {"newest": 3, "stable": 1}
    assert copy.tags == {"owner": "lab", "team": "nav"}


def test_the_filters_pick_the_skills_holding_them_page_by_page(catalog: Registry) -> None:
    nav = sorted(f"copy_{i:02d}" for i in range(0, COPIES, 3))
    arm = sorted({f"copy_{i:02d}" for i in range(COPIES)} - set(nav) | {"reach_b"})
    cases = {
        SkillFilter(tags=(("team", "nav"),)): nav,
        SkillFilter(tags=(("team", "arm"), ("stage", "prod"))): arm,  # stage: a version's tag
        SkillFilter(q="COPY_1"): [f"copy_{i}" for i in range(10, 20)],
        SkillFilter(q="f r"): ["reach_r"],  # in the spec only
        SkillFilter(predicate="r"): ["reach_r"],
    }
    for where, names in cases.items():
        found = []
        for offset in range(0, len(names) + 7, 7):
            page = catalog.list_skills(where, offset=offset, limit=7)
            assert page.count == len(names)
            found += [s.name for s in page.data]
        assert found == names, where
    beyond = catalog.list_skills(SkillFilter(tags=(("team", "nav"),)), offset=500)
    assert (beyond.data, beyond.count) == ((), len(nav))
