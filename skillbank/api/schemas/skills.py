"""Models of worlds, skills and their versions (``/worlds``, ``/skills``)."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import Field, TypeAdapter

from skillbank.api.schemas.base import Model, render
from skillbank.bounds import MAX_DB_INT
from skillbank.registry.domain import Skill, SkillVersion, World


class WorldRead(Model):
    """A world skills can be registered for, and its identity."""

    id: str
    description: str = ""
    signature: dict[str, Any]
    aliases: list[str] = Field(default_factory=list)
    source: str = Field(
        default="",
        description="Where the server's world comes from (built-in, entry point ..., file ...), "
        "or database for a world only the registry's rows still know",
    )
    world_fingerprint: str = Field(
        default="", description="sha256 of the world definition's identity"
    )
    package_versions: dict[str, str] = Field(
        default_factory=dict, description="Versions of the distributions the world's code is from"
    )
    capabilities: dict[str, bool] = Field(
        default_factory=dict, description="The optional capabilities the world declares"
    )
    definition: dict[str, Any] = Field(
        default_factory=dict, description="The world definition's canonical form"
    )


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


class WorldWarningRead(Model):
    """What registration accepted about a version's world: ``world_mismatch_accepted`` (the
    bundle's world fingerprint is not the server's; ``details.differences`` names the parts),
    ``package_versions_differ`` (``details.differences``: package, bundle, server)."""

    code: str
    message: str
    details: dict[str, Any] = Field(default_factory=dict)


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
    world_fingerprint: str = Field(
        default="", description="The world fingerprint the bundle was trained in"
    )
    world_package_versions: dict[str, str] = Field(
        default_factory=dict, description="The versions of the world's packages it was trained with"
    )
    world_warnings: list[WorldWarningRead] = Field(
        default_factory=list,
        description="What registration accepted about the world (stored with the version)",
    )
    lineage: dict[str, Any] | None = Field(
        default=None,
        description="Where the version came from, as recorded when it was registered: "
        "`method` (`train`: trained from scratch, with the `request` or `command` and its "
        "`config`; `fine_tune`: warm-started from `composition`, with its `components`; or "
        "the bundle manifest's lineage: `method`, `parents`, `details`); null when nothing "
        "was recorded",
        examples=[
            {
                "method": "fine_tune",
                "composition": "0b6f1c2e-5d4a-4f3e-9c8b-7a6d5e4f3a2b",
                "components": [{"skill": "phi1", "version": 1}, {"skill": "phi2", "version": 1}],
            }
        ],
    )
    finetuned_from: str | None = Field(
        default=None,
        description="The composition this version was fine-tuned from (it lists the version "
        "in its `finetuned`)",
    )
    tags: dict[str, str] = Field(
        default_factory=dict,
        description="The version's own tags (`PUT .../versions/{v}/tags/{key}`), by key",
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
    tags: dict[str, str] = Field(
        default_factory=dict, description="The skill's tags (`PUT .../tags/{key}`), by key"
    )


class SkillPage(Model):
    """One page of skills and the number matching the filters."""

    data: list[SkillRead]
    count: int


_SKILL_PAGE = TypeAdapter(SkillPage)


def render_skill_page(page: SkillPage) -> bytes:
    """The body of ``GET /skills``: the bytes :func:`~skillbank.api.schemas.base.render`
    writes, in one pass of pydantic's JSON writer rather than a dump to Python values and then
    the ``json`` module's (the page's hottest cost after its one statement). ``render``
    refuses NaN; a page holds no float to be one."""
    return _SKILL_PAGE.dump_json(page)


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
    return render(SkillVersionRead.of(version)) + render_skill_page(page)


class AliasUpdate(Model):
    """Body of ``PUT /skills/{name}/aliases/{alias}``."""

    version: Annotated[int, Field(ge=1, le=MAX_DB_INT)]


class TagUpdate(Model):
    """Body of ``PUT /skills/{name}/tags/{key}`` (and of a version's): the tag's value, checked
    by the registry (1 to 256 letters, digits or ``_ . : / @ + -``)."""

    value: Annotated[str, Field(min_length=1, max_length=256, examples=["production"])]
