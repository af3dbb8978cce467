"""The skill search: ``GET /skills`` filters, one statement for the page and one for the count.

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
tag are read from it rather than every skill tested; the filters on versions are correlated
``EXISTS`` probes of indexes ending in ``skill_id`` (revision 0007), which read no version
row. Only ``q`` reads the versions' specs.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.errors import InvalidRequestError
from skillbank.registry.models import (
    SkillRow,
    SkillTagRow,
    TagRow,
    VersionPredicateRow,
    VersionRow,
)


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


def _tagged(key: str, value: str) -> sa.ColumnElement[bool]:
    """Skills holding tag ``key=value`` themselves or on one of their versions."""
    on_skills = sa.select(SkillTagRow.skill_id).where(
        SkillTagRow.key == key, SkillTagRow.value == value
    )
    on_versions = (
        sa.select(VersionRow.skill_id)
        .join(TagRow, TagRow.version_id == VersionRow.id)
        .where(TagRow.key == key, TagRow.value == value)
    )
    return SkillRow.id.in_(sa.union(on_skills, on_versions))


def _text(q: str) -> sa.ColumnElement[bool]:
    """Skills whose name, or a version's spec, contains ``q`` (case-insensitive)."""
    pattern = "%" + _escape_like(q.lower()) + "%"
    in_spec = sa.func.lower(VersionRow.spec_text).like(pattern, escape="\\")
    return sa.or_(
        sa.func.lower(SkillRow.name).like(pattern, escape="\\"), _skills_with_versions(in_spec)
    )


def conditions(f: SkillFilter) -> list[sa.ColumnElement[bool]]:
    """The WHERE clauses on ``skills`` of a filter."""
    found: list[sa.ColumnElement[bool]] = []
    if f.prefix:
        found.append(SkillRow.name.like(_escape_like(f.prefix) + "%", escape="\\"))
    if f.world:
        found.append(_skills_with_versions(VersionRow.world_id == f.world))
    if f.predicate:
        found.append(
            _skills_with_versions(
                VersionPredicateRow.version_id == VersionRow.id,
                VersionPredicateRow.predicate == f.predicate,
            )
        )
    found.extend(_tagged(key, value) for key, value in f.tags)
    if f.world_fingerprint:
        found.append(_skills_with_versions(VersionRow.world_fingerprint == f.world_fingerprint))
    if f.fingerprint:
        found.append(_skills_with_versions(VersionRow.fingerprint == f.fingerprint))
    if f.creator:
        found.append(_skills_with_versions(VersionRow.created_by == f.creator))
    if f.created_after is not None:
        found.append(SkillRow.created_at >= _utc(f.created_after))
    if f.created_before is not None:
        found.append(SkillRow.created_at < _utc(f.created_before))
    if f.q:
        found.append(_text(f.q))
    return found


def search_skills(
    s: Session, f: SkillFilter, offset: int, limit: int
) -> tuple[list[SkillRow], int]:
    """The page of skills (by name) meeting every filter of ``f``, and how many do."""
    where = conditions(f)
    count = s.execute(sa.select(sa.func.count()).select_from(SkillRow).where(*where)).scalar_one()
    if offset >= count:
        return [], int(count)
    rows = s.execute(
        sa.select(SkillRow).where(*where).order_by(SkillRow.name).offset(offset).limit(limit)
    ).scalars()
    return list(rows), int(count)
