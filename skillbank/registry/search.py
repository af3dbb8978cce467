"""The skill search: ``GET /skills`` filters; the page and the count in one statement.

Every filter given must hold (AND); a skill matches

* ``world``: when a version of it is of that world;
* ``predicate``: when a version's spec uses that predicate;
* ``prefix``: when its name starts with it;
* ``tags`` (``(key, value)`` pairs): when, for each pair, the skill or one of its versions
  holds the tag;
* ``world_fingerprint`` / ``fingerprint``: when a version was trained in a world of that
  fingerprint / has a spec of that language fingerprint;
* ``creator``: when a version was registered by that principal;
* ``created_after`` / ``created_before``: when the skill was created at or after / before then;
* ``q``: when its name, or a version's spec, contains the text (case-insensitive).

The page is ordered by name (unique: a stable order for ``offset``/``limit``). A tag filter
is an ``IN`` over the skills an index of ``(key, value)`` names, so that the skills holding a
tag are read from it rather than every skill tested (a version's tag finds its skill in
``ix_skill_versions_id_skill_id``, revision 0009); a language fingerprint, which few specs
share, is an ``IN`` over its index entries too; the other filters on versions are correlated
``EXISTS`` probes of indexes ending in ``skill_id`` (revision 0007), which read no version
row. ``q`` reads every spec: on SQLite from the covering index of ``(skill_id, spec_text)``
(revision 0009), on PostgreSQL from the version rows.

One statement answers a search (:func:`search_skills`): the page's skills with their
versions, aliases and tags, and the count; it is built once for each shape of filter (which
filters are given, how many tags) and dialect, the values bound as parameters, since building
and compiling it costs more than running it on a page of 50.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import InstrumentedAttribute

from skillbank.errors import InvalidRequestError
from skillbank.registry.domain import SkillPage
from skillbank.registry.models import (
    AliasRow,
    SkillRow,
    SkillTagRow,
    TagRow,
    VersionPredicateRow,
    VersionRow,
)
from skillbank.registry.queries import SUMMARY_COLUMNS, skills_of_rows


@dataclass(frozen=True)
class SkillFilter:
    """What a skill search asks for (``None`` / empty: no filter on it)."""

    world: str | None = None
    predicate: str | None = None
    prefix: str | None = None
    tags: tuple[tuple[str, str], ...] = ()
    world_fingerprint: str | None = None
    fingerprint: str | None = None
    creator: str | None = None
    created_after: datetime | None = None
    created_before: datetime | None = None
    q: str | None = None


def _escape_like(text: str) -> str:
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")


def _utc(ts: datetime) -> datetime:
    """``ts`` in UTC (a naive time is taken as UTC, as everything stored is)."""
    if ts.tzinfo is None:
        return ts.replace(tzinfo=UTC)
    try:
        return ts.astimezone(UTC)
    except OverflowError:  # 0001-01-01 east of UTC, 9999-12-31 west of it
        raise InvalidRequestError(f"time {ts.isoformat()} is out of range in UTC") from None


def _skills_with_versions(*where: sa.ColumnElement[bool]) -> sa.ColumnElement[bool]:
    """Skills having a version meeting ``where``: a correlated ``EXISTS``, one probe of an
    index ending in ``skill_id`` per candidate skill (the candidates come from the selective
    filters: tags, name)."""
    return sa.exists().where(VersionRow.skill_id == SkillRow.id, *where)


def _tagged(n: int) -> sa.ColumnElement[bool]:
    """Skills holding the ``n``-th tag asked (parameters ``tag_key_n``, ``tag_value_n``)
    themselves or on one of their versions (the version's skill read from
    ``ix_skill_versions_id_skill_id``, revision 0009, not from the wide version row)."""
    key = sa.bindparam(f"tag_key_{n}", type_=sa.String)
    value = sa.bindparam(f"tag_value_{n}", type_=sa.String)
    on_skills = sa.select(SkillTagRow.skill_id).where(
        SkillTagRow.key == key, SkillTagRow.value == value
    )
    on_versions = (
        sa.select(VersionRow.skill_id)
        .join(TagRow, TagRow.version_id == VersionRow.id)
        .where(TagRow.key == key, TagRow.value == value)
    )
    # UNION ALL: a skill named twice is still one IN member, and no temporary B-tree dedupes
    return SkillRow.id.in_(sa.union_all(on_skills, on_versions))


def _text(sqlite: bool) -> sa.ColumnElement[bool]:
    """Skills whose name, or a version's spec, contains the text (parameter ``q``: the
    lower-case ``LIKE`` pattern), case-insensitive.

    SQLite's ``LIKE`` ignores the case of ASCII letters and its ``lower()`` changes no other,
    so there ``x LIKE q`` is ``lower(x) LIKE q`` and reads the specs from the covering index
    ``ix_skill_versions_skill_id_spec_text`` (revision 0009) rather than from every wide
    version row; PostgreSQL's ``LIKE`` is case-sensitive, so ``lower()`` stays.
    """
    pattern = sa.bindparam("q", type_=sa.String)

    def folded(column: InstrumentedAttribute[str]) -> sa.ColumnElement[str]:
        return column.expression if sqlite else sa.func.lower(column)

    in_specs = sa.select(VersionRow.skill_id).where(
        folded(VersionRow.spec_text).like(pattern, escape="\\")
    )
    return sa.or_(folded(SkillRow.name).like(pattern, escape="\\"), SkillRow.id.in_(in_specs))


@dataclass(frozen=True)
class _Shape:
    """Which filters a search gives (not their values): the statement of a search is built
    once per shape and dialect, its values bound as parameters."""

    prefix: bool
    world: bool
    predicate: bool
    tags: int
    world_fingerprint: bool
    fingerprint: bool
    creator: bool
    created_after: bool
    created_before: bool
    q: bool

    @classmethod
    def of(cls, f: SkillFilter) -> _Shape:
        return cls(
            prefix=bool(f.prefix),
            world=bool(f.world),
            predicate=bool(f.predicate),
            tags=len(f.tags),
            world_fingerprint=bool(f.world_fingerprint),
            fingerprint=bool(f.fingerprint),
            creator=bool(f.creator),
            created_after=f.created_after is not None,
            created_before=f.created_before is not None,
            q=bool(f.q),
        )


def parameters(f: SkillFilter) -> dict[str, Any]:
    """The values of a filter, by the names its statement binds them to."""
    given: dict[str, Any] = {
        "prefix": _escape_like(f.prefix or "") + "%",
        "world": f.world,
        "predicate": f.predicate,
        "world_fingerprint": f.world_fingerprint,
        "fingerprint": f.fingerprint,
        "creator": f.creator,
        "created_after": None if f.created_after is None else _utc(f.created_after),
        "created_before": None if f.created_before is None else _utc(f.created_before),
        "q": "%" + _escape_like((f.q or "").lower()) + "%",
    }
    for n, (key, value) in enumerate(f.tags):
        given[f"tag_key_{n}"], given[f"tag_value_{n}"] = key, value
    return given


def _conditions(shape: _Shape, sqlite: bool) -> list[sa.ColumnElement[bool]]:
    """The WHERE clauses on ``skills`` of a filter of ``shape`` (values: :func:`parameters`)."""
    found: list[sa.ColumnElement[bool]] = []
    if shape.prefix:
        found.append(SkillRow.name.like(sa.bindparam("prefix", type_=sa.String), escape="\\"))
    if shape.world:
        found.append(_skills_with_versions(VersionRow.world_id == sa.bindparam("world")))
    if shape.predicate:
        found.append(
            _skills_with_versions(
                VersionPredicateRow.version_id == VersionRow.id,
                VersionPredicateRow.predicate == sa.bindparam("predicate"),
            )
        )
    found.extend(_tagged(n) for n in range(shape.tags))
    if shape.world_fingerprint:
        found.append(
            _skills_with_versions(VersionRow.world_fingerprint == sa.bindparam("world_fingerprint"))
        )
    if shape.fingerprint:
        # a language is a few specs: the skills having it are read from its index entries
        # (``IN``), not probed skill by skill
        found.append(
            SkillRow.id.in_(
                sa.select(VersionRow.skill_id).where(
                    VersionRow.fingerprint == sa.bindparam("fingerprint")
                )
            )
        )
    if shape.creator:
        found.append(_skills_with_versions(VersionRow.created_by == sa.bindparam("creator")))
    if shape.created_after:
        found.append(SkillRow.created_at >= sa.bindparam("created_after"))
    if shape.created_before:
        found.append(SkillRow.created_at < sa.bindparam("created_before"))
    if shape.q:
        found.append(_text(sqlite))
    return found


def _skills_rows(page: sa.CTE) -> list[sa.Select[*tuple[Any, ...]]]:
    """The rows of the skills of ``page`` (columns ``id``, ``name``, ``created_at``) laid out
    as :data:`~skillbank.registry.queries.SKILL_BY_NAME_WHOLE`'s: their versions (kind 0, one
    of NULL versions for a skill without any), aliases (1) and tags (2)."""
    head = (page.c.id, page.c.name, page.c.created_at)
    n_summary = len(SUMMARY_COLUMNS) - 1  # version .. spec_text
    versions = sa.select(
        sa.literal(0).label("kind"),
        page.c.id.label("skill_id"),
        page.c.name,
        page.c.created_at.label("skill_created_at"),
        *SUMMARY_COLUMNS[1:],
        sa.null().label("alias"),
    ).outerjoin_from(page, VersionRow, VersionRow.skill_id == page.c.id)
    aliases = (
        sa.select(
            sa.literal(1),
            *head,
            VersionRow.version,
            *(sa.null() for _ in range(n_summary - 1)),
            AliasRow.alias,
        )
        .select_from(page)
        .join(AliasRow, AliasRow.skill_id == page.c.id)
        .join(VersionRow, VersionRow.id == AliasRow.version_id)
    )
    tags = sa.select(
        sa.literal(2),
        *head,
        *(sa.null() for _ in range(n_summary - 1)),
        SkillTagRow.value,
        SkillTagRow.key,
    ).join_from(page, SkillTagRow, SkillTagRow.skill_id == page.c.id)
    return [versions, aliases, tags]


@functools.lru_cache(maxsize=256)
def _page_statement(shape: _Shape, sqlite: bool) -> sa.CompoundSelect[*tuple[Any, ...]]:
    """The page of skills meeting a filter of ``shape`` and how many do, in one statement
    (one snapshot); parameters: :func:`parameters`, ``offset`` and ``limit``.

    The page (``page``, by name) is a common table expression read by three branches: a row
    for each of its skills' versions (kind 0; one of NULL versions for a skill without any),
    for each alias (kind 1, its version in ``version``) and for each tag (kind 2, the key in
    ``alias`` and the value in ``spec_text``), the layout of
    :data:`~skillbank.registry.queries.SKILL_BY_NAME_WHOLE`; a last row (kind 3) holds the
    count in ``skill_id``. So a page costs one statement, whatever its size, and no ORM object.

    With a tag or a language fingerprint among the filters, the skills matching are found
    once (``matched``, read twice, so made once by SQLite and PostgreSQL alike) for both the
    count and the page: those filters are ``IN`` lists the database reads the skills from,
    then sorts by name for the page, so a second pass would do the same work again. Without
    one, each is left to the database: the count reads the filters' indexes, the page walks
    the names in order and stops at ``limit``, which beats keeping every match when most
    skills match (a world, a text most specs hold).
    """
    where = _conditions(shape, sqlite)
    source: sa.FromClause = SkillRow.__table__
    if shape.tags or shape.fingerprint:
        source = (
            sa.select(SkillRow.id, SkillRow.name, SkillRow.created_at).where(*where).cte("matched")
        )
        where = []
    page = (
        sa.select(source.c.id, source.c.name, source.c.created_at)
        .where(*where)
        .order_by(source.c.name)
        .offset(sa.bindparam("offset", type_=sa.Integer))
        .limit(sa.bindparam("limit", type_=sa.Integer))
        .cte("page")
    )
    skills = _skills_rows(page)
    n_summary = len(SUMMARY_COLUMNS) - 1
    count = (
        sa.select(sa.literal(3), sa.func.count(), *(sa.null() for _ in range(n_summary + 3)))
        .select_from(source)
        .where(*where)
    )
    return sa.union_all(*skills, count).order_by(
        sa.literal_column("kind"), sa.literal_column("name"), sa.literal_column("version")
    )


def search_skills(conn: sa.Connection, f: SkillFilter, offset: int, limit: int) -> SkillPage:
    """The page of skills (by name) meeting every filter of ``f``, and how many do."""
    statement = _page_statement(_Shape.of(f), conn.dialect.name == "sqlite")
    rows = conn.execute(statement, {**parameters(f), "offset": offset, "limit": limit}).all()
    return SkillPage(tuple(skills_of_rows(rows[:-1])), int(rows[-1].skill_id))
