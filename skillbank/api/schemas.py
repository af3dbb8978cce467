"""Request and response models of the REST API (shared with :mod:`skillbank.client`)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi.responses import JSONResponse
from pydantic import BaseModel, ConfigDict, Field

from skillbank.bounds import MAX_DB_INT
from skillbank.registry.domain import Skill, SkillVersion, VersionSummary, World


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True)


class ErrorDetail(_Model):
    """What went wrong: a stable code, a human message and structured details."""

    code: str = Field(examples=["skill_not_found"])
    message: str
    details: dict[str, Any] = Field(default_factory=dict)


class ErrorResponse(_Model):
    """The shape of every error answer."""

    error: ErrorDetail


class HealthRead(_Model):
    """The registry is up, its database reachable and its schema at head."""

    status: Literal["ok"] = "ok"
    database: str = Field(description="Database backend (sqlite or postgresql)")
    schema_revision: str | None
    schema_head: str


class WorldRead(_Model):
    """A world skills can be registered for."""

    id: str
    description: str = ""
    signature: dict[str, Any]


class WorldPage(_Model):
    """Every known world."""

    data: list[WorldRead]
    count: int

    @classmethod
    def of(cls, worlds: tuple[World, ...]) -> WorldPage:
        """From domain values."""
        items = [
            WorldRead(id=w.id, description=w.description, signature=dict(w.signature))
            for w in worlds
        ]
        return cls(data=items, count=len(items))


class ModelSpecRead(_Model):
    """A critic's or actor's architecture description."""

    kind: str
    arch: dict[str, Any] = Field(default_factory=dict)


class ArtifactRead(_Model):
    """One file of a version's bundle."""

    role: str
    filename: str
    sha256: str
    size: int


class RegistrationWarning(_Model):
    """Something a registration did not refuse but should tell: ``equivalent_spec`` (another
    skill of the world has a spec of the same language)."""

    code: Literal["equivalent_spec"]
    message: str
    skill: str
    version: int
    spec: str


class SkillVersionRead(_Model):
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

    @classmethod
    def of(cls, v: SkillVersion) -> SkillVersionRead:
        """From a domain value."""
        return cls(
            name=v.name,
            version=v.version,
            version_label=v.version_label,
            spec=v.spec,
            canonical_spec=v.canonical_spec,
            world_id=v.world_id,
            observation_space=dict(v.observation_space),
            action_space=dict(v.action_space),
            algorithm=v.algorithm,
            config=dict(v.config),
            discount=v.discount,
            reward_mode=v.reward_mode,
            critic=ModelSpecRead(**v.critic),
            actor=None if v.actor is None else ModelSpecRead(**v.actor),
            training_record=dict(v.training_record),
            predicates=list(v.predicates),
            bundle_sha256=v.bundle_sha256,
            bundle_size=v.bundle_size,
            created_at=v.created_at,
            created_by=v.created_by,
            archived=v.archived,
            aliases=list(v.aliases),
            artifacts=[
                ArtifactRead(role=a.role, filename=a.filename, sha256=a.sha256, size=a.size)
                for a in v.artifacts
            ],
            fingerprint=v.fingerprint,
        )


class VersionSummaryRead(_Model):
    """A version as listed under its skill."""

    version: int
    version_label: str
    created_at: datetime
    archived: bool
    bundle_sha256: str

    @classmethod
    def of(cls, v: VersionSummary) -> VersionSummaryRead:
        """From a domain value."""
        return cls(
            version=v.version,
            version_label=v.version_label,
            created_at=v.created_at,
            archived=v.archived,
            bundle_sha256=v.bundle_sha256,
        )


class SkillRead(_Model):
    """A skill: its versions, aliases and latest (newest not archived) version."""

    name: str
    created_at: datetime
    latest: int | None
    spec: str
    world_ids: list[str]
    aliases: dict[str, int]
    versions: list[VersionSummaryRead]

    @classmethod
    def of(cls, s: Skill) -> SkillRead:
        """From a domain value."""
        return cls(
            name=s.name,
            created_at=s.created_at,
            latest=s.latest,
            spec=s.spec,
            world_ids=list(s.world_ids),
            aliases=dict(s.aliases),
            versions=[VersionSummaryRead.of(v) for v in s.versions],
        )


class SkillPage(_Model):
    """One page of skills and the number matching the filters."""

    data: list[SkillRead]
    count: int


class SkillMatchRead(_Model):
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


def render(model: BaseModel) -> bytes:
    """The body of the answer of a route returning ``model`` (its JSON dump in a
    :class:`JSONResponse`, which refuses NaN and writes UTF-8)."""
    return bytes(JSONResponse(model.model_dump(mode="json")).body)


def render_new_version(version: SkillVersion, skill: Skill) -> bytes:
    """What the reads of a new version answer: ``GET /skills/{name}/versions/{n}`` (and the
    registration's own 201), ``GET /skills/{name}`` and the ``GET /skills`` page holding it.

    The registry calls this before committing the version (its ``present``), so that a
    version is stored only if these answers can be written.
    """
    page = SkillPage(data=[SkillRead.of(skill)], count=1)
    return render(SkillVersionRead.of(version)) + render(page)


class AliasUpdate(_Model):
    """Body of ``PUT /skills/{name}/aliases/{alias}``."""

    version: Annotated[int, Field(ge=1, le=MAX_DB_INT)]


#: Patterns of path and query parameters (restricting them keeps control characters out).
SKILL_NAME_PATTERN = r"^[A-Za-z][A-Za-z0-9_]{0,63}$"
ALIAS_PATTERN = r"^[A-Za-z][A-Za-z0-9_\-]{0,63}$"
#: A version number has at most as many digits as MAX_DB_INT; its value is checked where it is
#: read (:func:`skillbank.bounds.db_int`), so that a longer number never reaches a query.
VERSION_REF_PATTERN = (
    rf"^(latest|[1-9][0-9]{{0,{len(str(MAX_DB_INT)) - 1}}}|[A-Za-z][A-Za-z0-9_\-]{{0,63}})$"
)
WORLD_ID_PATTERN = r"^[A-Za-z0-9_./\-]{1,128}$"
PREDICATE_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]{0,127}$"
PREFIX_PATTERN = r"^[A-Za-z0-9_]{0,64}$"
