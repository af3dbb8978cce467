"""What the pages show, read through the same stores and response models as the API.

Every page renders the API's own read models (:class:`SkillRead`, :class:`SkillVersionRead`,
:class:`CompositionRead`, :class:`JobRead`, :class:`ValidationRead`, :class:`TrainingRead`)
built by the same functions the routes call, so a page shows nothing a ``GET`` under
``/api/v1`` would not. The
one read the API's routes do not list is the validations of a skill version (each is served by
``GET /api/v1/validations/{id}``); :func:`version_validations` finds their ids.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import sqlalchemy as sa

from skillbank.api.routes.compositions import composition_read
from skillbank.api.schemas import (
    CompositionRead,
    JobRead,
    SkillRead,
    SkillVersionRead,
    TrainingRead,
    ValidationRead,
)
from skillbank.registry import Registry
from skillbank.registry.compositions import CompositionStore
from skillbank.registry.jobs import JobStore
from skillbank.registry.models import SkillRow, VersionRow
from skillbank.registry.search import SkillFilter
from skillbank.registry.trainings import TrainingStore
from skillbank.registry.validations import ValidationStore
from skillbank.registry.work_models import ValidationRow

#: Page sizes, as the API's ``limit`` (default 50, at most 200).
DEFAULT_LIMIT, MAX_LIMIT = 50, 200


@dataclass(frozen=True)
class Success:
    """A validated success rate with its interval."""

    successes: int
    episodes: int
    rate: float
    low: float
    high: float
    interval: str

    @classmethod
    def of(cls, report: Mapping[str, Any] | None) -> Success | None:
        """From a validation report (None without one or when it lacks the figures)."""
        if not report:
            return None
        try:
            return cls(
                int(report["successes"]),
                int(report["episodes"]),
                float(report["success_rate"]),
                float(report["ci_low"]),
                float(report["ci_high"]),
                str(report.get("interval", "wilson")),
            )
        except (KeyError, TypeError, ValueError):
            return None


@dataclass(frozen=True)
class SkillLine:
    """One row of the skills table."""

    skill: SkillRead
    updated: datetime
    success: Success | None


@dataclass(frozen=True)
class SkillListing:
    """One page of the skills table."""

    rows: tuple[SkillLine, ...]
    count: int
    offset: int
    limit: int


def list_skills(registry: Registry, where: SkillFilter, *, offset: int, limit: int) -> SkillListing:
    """A page of skills as ``GET /api/v1/skills`` answers it, with each latest version's
    newest validated success."""
    page = registry.list_skills(where, offset=offset, limit=limit)
    skills = [SkillRead.of(s) for s in page.data]
    wanted = {(s.name, s.latest) for s in skills if s.latest is not None}
    found = latest_success(registry, wanted)
    rows = tuple(
        SkillLine(
            skill=s,
            updated=max([v.created_at for v in s.versions] or [s.created_at]),
            success=found.get((s.name, s.latest)) if s.latest is not None else None,
        )
        for s in skills
    )
    return SkillListing(rows, page.count, offset, limit)


def latest_success(
    registry: Registry, versions: set[tuple[str, int]]
) -> dict[tuple[str, int], Success]:
    """The newest validated success of each ``(skill, version)`` (one query for all)."""
    if not versions:
        return {}
    names = sorted({name for name, _ in versions})
    query = (
        sa.select(SkillRow.name, VersionRow.version, ValidationRow.report)
        .join(VersionRow, VersionRow.id == ValidationRow.version_id)
        .join(SkillRow, SkillRow.id == VersionRow.skill_id)
        .where(SkillRow.name.in_(names), ValidationRow.report.is_not(None))
        .order_by(ValidationRow.created_at, ValidationRow.id)
    )
    out: dict[tuple[str, int], Success] = {}
    with registry.db.session() as s:
        for name, number, report in s.execute(query).all():
            key = (str(name), int(number))
            success = Success.of(report)
            if key in versions and success is not None:
                out[key] = success  # ordered oldest first: the newest wins
    return out


def version_validations(registry: Registry, version_id: int) -> list[ValidationRead]:
    """The validations of a skill version, oldest first, as ``GET /validations/{id}`` shows
    each."""
    return [ValidationRead.of(v) for v in ValidationStore(registry.db).of_version(version_id)]


@dataclass(frozen=True)
class VersionView:
    """A version's page: the version, its skill, its FSPA document and its validations, and
    the composition it was fine-tuned from (as ``GET /api/v1/compositions/{id}`` shows it)."""

    skill: SkillRead
    version: SkillVersionRead
    fspa: Mapping[str, Any]
    validations: tuple[ValidationRead, ...]
    origin: CompositionRead | None = None


def version_view(registry: Registry, name: str, ref: str) -> VersionView:
    """The version ``ref`` of skill ``name`` (404 errors as the API raises them)."""
    skill = registry.get_skill(name)
    if ref == "latest" and skill.latest is None and skill.versions:
        ref = str(skill.versions[-1].version)  # every version archived: show the newest
    version = registry.get_version(name, ref)
    origin = None
    if version.finetuned_from is not None:
        origin = get_composition(registry, version.finetuned_from)
    return VersionView(
        skill=SkillRead.of(skill),
        version=SkillVersionRead.of(version),
        fspa=version.fspa,
        validations=tuple(version_validations(registry, version.id)),
        origin=origin,
    )


def list_compositions(
    registry: Registry, offset: int, limit: int
) -> tuple[list[CompositionRead], int]:
    """A page of compositions as ``GET /api/v1/compositions`` answers it."""
    items, count = CompositionStore(registry).list(offset=offset, limit=limit)
    validations = ValidationStore(registry.db).of_compositions([c.id for c in items])
    return [composition_read(registry, c, validations[c.id]) for c in items], count


def get_composition(registry: Registry, composition_id: str) -> CompositionRead:
    """A composition as ``GET /api/v1/compositions/{id}`` answers it."""
    return composition_read(registry, CompositionStore(registry).get(composition_id))


def component_documents(registry: Registry, c: CompositionRead) -> list[Mapping[str, Any]]:
    """The FSPA documents of a composition's operands (as ``GET .../fspa`` lists them)."""
    return [registry.get_version(op.skill, op.version).fspa for op in c.operands]


def jobs_by_status(registry: Registry, limit: int = 50) -> dict[str, list[JobRead]]:
    """The newest jobs of each status, as ``GET /api/v1/jobs?status=...`` lists them."""
    store = JobStore(registry.db)
    return {
        status: [JobRead.of(j) for j in store.list(status=status, kind=None, offset=0, limit=limit)]
        for status in ("running", "queued", "failed", "cancelled", "succeeded")
    }


def list_trainings(registry: Registry, offset: int, limit: int) -> tuple[list[TrainingRead], int]:
    """A page of trainings as ``GET /api/v1/trainings`` answers it."""
    items, count = TrainingStore(registry.db).list(offset=offset, limit=limit)
    return [TrainingRead.of(t) for t in items], count


def get_training(registry: Registry, training_id: str) -> TrainingRead:
    """A training as ``GET /api/v1/trainings/{id}`` answers it."""
    return TrainingRead.of(TrainingStore(registry.db).get(training_id))


def page_links(count: int, offset: int, limit: int) -> dict[str, int | None]:
    """Offsets of the previous and next pages (None at either end)."""
    return {
        "prev": max(0, offset - limit) if offset > 0 else None,
        "next": offset + limit if offset + limit < count else None,
    }


def first_trajectories(validations: Sequence[ValidationRead]) -> list[Mapping[str, Any]]:
    """The episodes kept by the newest validation that kept any."""
    for v in reversed(validations):
        kept = (v.report or {}).get("trajectories") or []
        if kept:
            return [t for t in kept if isinstance(t, Mapping)]
    return []
