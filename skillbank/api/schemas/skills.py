"""Models of worlds, skills and their versions (``/worlds``, ``/skills``)."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import Field

from skillbank.api.schemas.base import Model, render
from skillbank.bounds import MAX_DB_INT
from skillbank.registry.domain import Skill, SkillVersion, World


class WorldRead(Model):
    """A world skills can be registered for."""

    id: str
    description: str = ""
    signature: dict[str, Any]


class WorldPage(Model):
    """Every known world."""

    data: list[WorldRead]
    count: int

    @classmethod
    def of_all(cls, worlds: Sequence[World]) -> WorldPage:
        """From domain values."""
        return cls(data=[WorldRead.of(w) for w in worlds], count=len(worlds))


class ModelSpecRead(Model):
    """A critic's or actor's architecture description."""

    kind: str
    arch: dict[str, Any] = Field(default_factory=dict)


class ArtifactRead(Model):
    """One file of a version's bundle."""

    role: str
    filename: str
    sha256: str
    size: int


class RegistrationWarning(Model):
    """Something a registration did not refuse but should tell: ``equivalent_spec`` (another
    skill of the world has a spec of the same language)."""

    code: Literal["equivalent_spec"]
    message: str
    skill: str
    version: int
    spec: str


class SkillVersionRead(Model):
    """A registered (immutable) skill version. Its FSPA is at ``.../fspa``."""

    name: str
    version: int
    version_label: str
    spec: str
    canonical_spec: str
    world_id: str
    observation_space: dict[str, Any]
    action_space: dict[str, Any]
    algorithm: str
    config: dict[str, Any]
    discount: float
    reward_mode: str
    critic: ModelSpecRead
    actor: ModelSpecRead | None
    training_record: dict[str, Any]
    predicates: list[str]
    bundle_sha256: str
    bundle_size: int
    created_at: datetime
    created_by: str | None
    archived: bool
    aliases: list[str]
    artifacts: list[ArtifactRead]
    fingerprint: str = Field(
        default="",
        description="sha256 of the spec's canonical minimal automaton: equal for specs of "
        "the same language over the same predicates",
    )
    warnings: list[RegistrationWarning] = Field(
        default_factory=list, description="Registration only: what it did not refuse"
    )


class VersionSummaryRead(Model):
    """A version as listed under its skill."""

    version: int
    version_label: str
    created_at: datetime
    archived: bool
    bundle_sha256: str


class SkillRead(Model):
    """A skill: its versions, aliases and latest (newest not archived) version."""

    name: str
    created_at: datetime
    latest: int | None
    spec: str
    world_ids: list[str]
    aliases: dict[str, int]
    versions: list[VersionSummaryRead]


class SkillPage(Model):
    """One page of skills and the number matching the filters."""

    data: list[SkillRead]
    count: int


class SkillMatchRead(Model):
    """A version found by meaning, and how its language relates to the asked spec's."""

    name: str
    version: int
    spec: str
    fingerprint: str
    relation: Literal["equivalent", "implies", "implied_by"]
    states_searched: int = Field(description="Pairs of states the exact check visited")


class SkillSearchPage(SkillPage):
    """Skills found by meaning (``equivalent_to``, ``implies``): the page of skills having a
    matching version, and the matching versions themselves (newest first)."""

    spec: str = Field(description="The asked spec, as parsed")
    world_id: str
    fingerprint: str = Field(description="The asked spec's language fingerprint")
    matches: list[SkillMatchRead]
    scanned: int = Field(description="Versions whose language was decided (``implies``)")
    truncated: bool = Field(description="More versions exist than ``implies`` scanned")


def render_new_version(version: SkillVersion, skill: Skill) -> bytes:
    """What the reads of a new version answer: ``GET /skills/{name}/versions/{n}`` (and the
    registration's own 201), ``GET /skills/{name}`` and the ``GET /skills`` page holding it.

    The registry calls this before committing the version (its ``present``), so that a
    version is stored only if these answers can be written.
    """
    page = SkillPage(data=[SkillRead.of(skill)], count=1)
    return render(SkillVersionRead.of(version)) + render(page)


class AliasUpdate(Model):
    """Body of ``PUT /skills/{name}/aliases/{alias}``."""

    version: Annotated[int, Field(ge=1, le=MAX_DB_INT)]
