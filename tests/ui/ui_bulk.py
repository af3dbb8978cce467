"""Many skills at once, for paging tests and the UI benchmark: copies of a registered version.

Registering a bundle verifies and admits it (about a third of a second for a small one), far
too slow for 10,000 skills; these copies are rows inserted in bulk, each a new skill whose one
version has the template's columns, predicates and artifacts (the same blobs). Reads treat
them as any registered version.
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa

from skillbank.registry import Registry
from skillbank.registry.models import (
    SkillRow,
    VersionArtifactRow,
    VersionPredicateRow,
    VersionRow,
    utcnow,
)

_BATCH = 1000


def clone_skills(registry: Registry, template: str, prefix: str, n: int) -> list[str]:
    """Insert ``n`` skills ``{prefix}00000`` ... copying ``template``'s latest version."""
    names = [f"{prefix}{i:05d}" for i in range(n)]
    with registry.db.session(write=True) as s:
        row = (
            s.execute(
                sa.select(VersionRow)
                .join(SkillRow, SkillRow.id == VersionRow.skill_id)
                .where(SkillRow.name == template)
                .order_by(VersionRow.version.desc())
            )
            .scalars()
            .first()
        )
        if row is None:
            raise LookupError(f"no skill {template!r} to copy")
        columns = {
            c.name: getattr(row, c.name)
            for c in VersionRow.__table__.columns
            if c.name not in ("id", "skill_id", "version")
        }
        predicates = list(
            s.execute(
                sa.select(VersionPredicateRow.predicate).where(
                    VersionPredicateRow.version_id == row.id
                )
            ).scalars()
        )
        artifacts = [
            {"role": a.role, "filename": a.filename, "blob_sha256": a.blob_sha256}
            for a in s.execute(
                sa.select(VersionArtifactRow).where(VersionArtifactRow.version_id == row.id)
            ).scalars()
        ]
    for start in range(0, n, _BATCH):
        _insert(registry, names[start : start + _BATCH], columns, predicates, artifacts)
    return names


def _insert(
    registry: Registry,
    names: list[str],
    columns: dict[str, Any],
    predicates: list[str],
    artifacts: list[dict[str, Any]],
) -> None:
    now = utcnow()
    with registry.db.session(write=True) as s:
        s.execute(
            sa.insert(SkillRow), [{"name": n, "next_version": 2, "created_at": now} for n in names]
        )
        ids = dict(
            (str(n), int(i))
            for n, i in s.execute(
                sa.select(SkillRow.name, SkillRow.id).where(SkillRow.name.in_(names))
            )
        )
        s.execute(
            sa.insert(VersionRow),
            [{**columns, "skill_id": ids[n], "version": 1, "created_at": now} for n in names],
        )
        version_ids = list(
            s.execute(
                sa.select(VersionRow.id).where(VersionRow.skill_id.in_(list(ids.values())))
            ).scalars()
        )
        if predicates:
            s.execute(
                sa.insert(VersionPredicateRow),
                [{"version_id": v, "predicate": p} for v in version_ids for p in predicates],
            )
        if artifacts:
            s.execute(
                sa.insert(VersionArtifactRow),
                [{**a, "version_id": v} for v in version_ids for a in artifacts],
            )
