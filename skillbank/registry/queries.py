"""Read queries of the store and the conversion of rows to domain values."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Session

from skillbank.registry.domain import Artifact, Skill, SkillVersion, VersionSummary
from skillbank.registry.models import (
    AliasRow,
    BlobRow,
    SkillRow,
    SkillTagRow,
    TagRow,
    VersionArtifactRow,
    VersionPredicateRow,
    VersionRow,
)


def aware(ts: datetime) -> datetime:
    """SQLite hands back naive datetimes; everything stored is UTC."""
    return ts if ts.tzinfo is not None else ts.replace(tzinfo=UTC)


def version_to_domain(s: Session, row: VersionRow, name: str) -> SkillVersion:
    """A version row, with its aliases, predicates and artifacts, as a frozen value."""
    aliases = s.execute(
        sa.select(AliasRow.alias).where(AliasRow.version_id == row.id).order_by(AliasRow.alias)
    ).scalars()
    predicates = s.execute(
        sa.select(VersionPredicateRow.predicate)
        .where(VersionPredicateRow.version_id == row.id)
        .order_by(VersionPredicateRow.predicate)
    ).scalars()
    artifacts = s.execute(
        sa.select(
            VersionArtifactRow.role,
            VersionArtifactRow.filename,
            BlobRow.sha256,
            BlobRow.size,
            BlobRow.crc32,
        )
        .join(BlobRow, BlobRow.sha256 == VersionArtifactRow.blob_sha256)
        .where(VersionArtifactRow.version_id == row.id)
        .order_by(VersionArtifactRow.filename)
    ).all()
    tags = s.execute(
        sa.select(TagRow.key, TagRow.value).where(TagRow.version_id == row.id).order_by(TagRow.key)
    ).all()
    return SkillVersion(
        name=name,
        version=row.version,
        version_label=row.version_label,
        spec=row.spec_text,
        canonical_spec=row.canonical_spec,
        fspa=row.fspa,
        world_id=row.world_id,
        observation_space=row.observation_space,
        action_space=row.action_space,
        algorithm=row.algorithm,
        config=row.config,
        discount=row.discount,
        reward_mode=row.reward_mode,
        critic={"kind": row.critic_kind, "arch": row.critic_arch},
        actor=None if row.actor_kind is None else {"kind": row.actor_kind, "arch": row.actor_arch},
        training_record=row.training_record,
        predicates=tuple(predicates),
        bundle_sha256=row.bundle_sha256,
        bundle_size=row.bundle_size,
        created_at=aware(row.created_at),
        created_by=row.created_by,
        archived=row.archived,
        aliases=tuple(aliases),
        artifacts=tuple(Artifact(*a) for a in artifacts),
        id=row.id,
        fingerprint=row.fingerprint,
        world_fingerprint=row.world_fingerprint,
        world_package_versions=row.world_package_versions,
        world_warnings=tuple(row.world_warnings),
        lineage=None if row.lineage is None else dict(row.lineage),
        finetuned_from=row.finetuned_from,
        tags=dict(tags),
    )


#: The columns of a version a skill's listing shows (the first: its skill's id).
SUMMARY_COLUMNS = (
    VersionRow.skill_id,
    VersionRow.version,
    VersionRow.version_label,
    VersionRow.created_at,
    VersionRow.archived,
    VersionRow.bundle_sha256,
    VersionRow.world_id,
    VersionRow.spec_text,
)

# Built once: constructing a statement costs more than running it on a small page; the
# expanding parameter takes the list of skill ids.
_SUMMARIES_OF = (
    sa.select(*SUMMARY_COLUMNS)
    .where(VersionRow.skill_id.in_(sa.bindparam("ids", expanding=True)))
    .order_by(VersionRow.version)
)
_ALIASES_OF = (
    sa.select(AliasRow.skill_id, AliasRow.alias, VersionRow.version)
    .join(VersionRow, VersionRow.id == AliasRow.version_id)
    .where(AliasRow.skill_id.in_(sa.bindparam("ids", expanding=True)))
)
_TAGS_OF = (
    sa.select(SkillTagRow.skill_id, SkillTagRow.key, SkillTagRow.value)
    .where(SkillTagRow.skill_id.in_(sa.bindparam("ids", expanding=True)))
    .order_by(SkillTagRow.key)
)
#: A skill row by its name (parameter ``name``).
SKILL_BY_NAME = sa.select(SkillRow).where(SkillRow.name == sa.bindparam("name"))
_VERSION_ROWS = (
    sa.select(
        sa.literal(0).label("kind"),
        SkillRow.id.label("skill_id"),
        SkillRow.name,
        SkillRow.created_at.label("skill_created_at"),
        *SUMMARY_COLUMNS[1:],
        sa.null().label("alias"),
    )
    .outerjoin(VersionRow, VersionRow.skill_id == SkillRow.id)
    .where(SkillRow.name == sa.bindparam("name"))
)
_ALIAS_ROWS = (
    sa.select(
        sa.literal(1),
        SkillRow.id,
        SkillRow.name,
        SkillRow.created_at,
        VersionRow.version,
        *(sa.null() for _ in SUMMARY_COLUMNS[2:]),
        AliasRow.alias,
    )
    .select_from(AliasRow)
    .join(SkillRow, SkillRow.id == AliasRow.skill_id)
    .join(VersionRow, VersionRow.id == AliasRow.version_id)
    .where(SkillRow.name == sa.bindparam("name"))
)
# a tag's value in the spec's column and its key in the alias's
_TAG_ROWS = (
    sa.select(
        sa.literal(2),
        SkillRow.id,
        SkillRow.name,
        SkillRow.created_at,
        *(sa.null() for _ in SUMMARY_COLUMNS[1:-1]),
        SkillTagRow.value,
        SkillTagRow.key,
    )
    .select_from(SkillTagRow)
    .join(SkillRow, SkillRow.id == SkillTagRow.skill_id)
    .where(SkillRow.name == sa.bindparam("name"))
)
#: One skill by name (``name``) in one statement, so one snapshot without a transaction:
#: a row (``kind`` 0) for each version with its summary columns (one of NULL versions for a
#: skill without any), by number, then a row (``kind`` 1) for each alias with its version,
#: then a row (``kind`` 2) for each of the skill's tags (key in ``alias``, value in
#: ``spec_text``).
SKILL_BY_NAME_WHOLE: sa.CompoundSelect[*tuple[Any, ...]] = sa.union_all(
    _VERSION_ROWS, _ALIAS_ROWS, _TAG_ROWS
).order_by(sa.literal_column("kind"), sa.literal_column("version"))


def _skill(
    name: str,
    created_at: datetime,
    vs: Sequence[Sequence[Any]],
    aliases: dict[str, int],
    tags: dict[str, str],
) -> Skill:
    """A skill from its versions' summary columns (``SUMMARY_COLUMNS[1:]``: version, label,
    created_at, archived, bundle_sha256, world_id, spec_text; by number), its aliases and its
    tags."""
    live = [v for v in vs if not v[3]]
    latest = live[-1] if live else None
    return Skill(
        name=name,
        created_at=aware(created_at),
        latest=latest[0] if latest else None,
        versions=tuple(VersionSummary(v[0], v[1], aware(v[2]), v[3], v[4]) for v in vs),
        aliases=dict(sorted(aliases.items())),
        world_ids=tuple(sorted({v[5] for v in vs})),
        spec=(latest or vs[-1])[6] if vs else "",
        tags=dict(sorted(tags.items())),
    )


def skills_to_domain(s: Session, rows: Sequence[SkillRow]) -> list[Skill]:
    """Skill rows with their versions, aliases and tags (four queries for the whole page)."""
    ids = [r.id for r in rows]
    versions: dict[int, list[Any]] = defaultdict(list)  # rows of SUMMARY_COLUMNS[1:]
    # the summary's columns only: a whole row would decode every JSON column of every version
    for v in s.execute(_SUMMARIES_OF, {"ids": ids}):
        versions[v[0]].append(v[1:])
    aliases: dict[int, dict[str, int]] = defaultdict(dict)
    for skill_id, alias, number in s.execute(_ALIASES_OF, {"ids": ids}).all():
        aliases[skill_id][alias] = number
    tags: dict[int, dict[str, str]] = defaultdict(dict)
    for skill_id, key, value in s.execute(_TAGS_OF, {"ids": ids}).all():
        tags[skill_id][key] = value
    return [_skill(r.name, r.created_at, versions[r.id], aliases[r.id], tags[r.id]) for r in rows]


def skills_of_rows(rows: Sequence[Sequence[Any]]) -> list[Skill]:
    """Skills from rows laid out as :data:`SKILL_BY_NAME_WHOLE`'s (``kind``, ``skill_id``,
    ``name``, ``skill_created_at``, the summary columns, ``alias``): kind 0 a version (NULL
    versions for a skill without any), 1 an alias (its version in ``version``), 2 a tag (key
    in ``alias``, value in ``spec_text``); the skills in the order of their first version
    row, each skill's versions in the order given. Rows are read by position: this is the
    listing's inner loop."""
    heads: dict[int, tuple[str, datetime]] = {}
    versions: dict[int, list[Sequence[Any]]] = defaultdict(list)
    aliases: dict[int, dict[str, int]] = defaultdict(dict)
    tags: dict[int, dict[str, str]] = defaultdict(dict)
    for row in rows:
        kind, skill_id = row[0], row[1]
        if kind == 0:
            if skill_id not in heads:
                heads[skill_id] = (row[2], row[3])
            if row[4] is not None:
                versions[skill_id].append(row[4:11])
        elif kind == 1:
            aliases[skill_id][row[11]] = row[4]
        else:
            tags[skill_id][row[11]] = row[10]
    return [
        _skill(name, created_at, versions[i], aliases[i], tags[i])
        for i, (name, created_at) in heads.items()
    ]


def skill_by_name(conn: sa.Connection, name: str) -> Skill | None:
    """One skill with its versions and aliases, in one statement (``None``: no such skill).

    The registry's most frequent read: a plain statement on a connection, no ORM session.
    """
    found = skills_of_rows(conn.execute(SKILL_BY_NAME_WHOLE, {"name": name}).all())
    return found[0] if found else None


def newest_first(s: Session, model: Any, offset: int, limit: int) -> tuple[list[Any], int]:
    """A page of ``model``'s rows, newest first (then by id: a stable order), and how many
    rows there are."""
    count = s.execute(sa.select(sa.func.count()).select_from(model)).scalar_one()
    rows = s.execute(
        sa.select(model).order_by(model.created_at.desc(), model.id).offset(offset).limit(limit)
    ).scalars()
    return list(rows), int(count)
