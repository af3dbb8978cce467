"""Plain frozen values the registry returns (never ORM rows)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

SCOPES = ("read", "write", "admin")


@dataclass(frozen=True)
class BlobInfo:
    """A stored blob."""

    sha256: str
    size: int
    crc32: int
    chunk_size: int
    n_chunks: int


@dataclass(frozen=True)
class Artifact:
    """File ``filename`` of a version's bundle, stored as blob ``sha256``."""

    role: str
    filename: str
    sha256: str
    size: int
    crc32: int


@dataclass(frozen=True)
class World:
    """A world, its state signature (a ``StateSignature.to_dict()``) and its identity.

    :param source: where the server's world comes from (``built-in``, ``entry point ...``,
        ``file ...``), or ``database`` for a world only the registry's rows still know.
    :param world_fingerprint: the hash of the definition's identity.
    :param package_versions: ``distribution -> version`` of the world's code.
    :param capabilities: which optional capabilities the world declares.
    :param definition: the definition's canonical form (``WorldDefinition.to_json()``).
    """

    id: str
    signature: Mapping[str, Any]
    description: str = ""
    aliases: tuple[str, ...] = ()
    source: str = ""
    world_fingerprint: str = ""
    package_versions: Mapping[str, str] = field(default_factory=dict)
    capabilities: Mapping[str, bool] = field(default_factory=dict)
    definition: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SkillVersion:
    """One registered, immutable version of a skill."""

    name: str
    version: int
    version_label: str
    spec: str
    canonical_spec: str
    fspa: Mapping[str, Any]
    world_id: str
    observation_space: Mapping[str, Any]
    action_space: Mapping[str, Any]
    algorithm: str
    config: Mapping[str, Any]
    discount: float
    reward_mode: str
    critic: Mapping[str, Any]
    actor: Mapping[str, Any] | None
    training_record: Mapping[str, Any]
    predicates: tuple[str, ...]
    bundle_sha256: str
    bundle_size: int
    created_at: datetime
    created_by: str | None
    archived: bool
    aliases: tuple[str, ...] = ()
    artifacts: tuple[Artifact, ...] = ()
    id: int = field(default=0, compare=False)
    #: sha256 of the spec's canonical minimal automaton: equal for specs of equal language
    fingerprint: str = ""
    #: the world's fingerprint and package versions as the bundle recorded them
    world_fingerprint: str = ""
    world_package_versions: Mapping[str, str] = field(default_factory=dict)
    #: what registration accepted about the world: ``{"code", "message", "details"}`` each
    world_warnings: tuple[Mapping[str, Any], ...] = ()
    #: where the version came from (``{"method": ...}``; None when it was not recorded)
    lineage: Mapping[str, Any] | None = None
    #: the composition it was fine-tuned from, if any
    finetuned_from: str | None = None
    #: the version's own tags (``key -> value``, by key)
    tags: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class VersionSummary:
    """A version as listed under its skill."""

    version: int
    version_label: str
    created_at: datetime
    archived: bool
    bundle_sha256: str


@dataclass(frozen=True)
class Skill:
    """A skill name with its versions and aliases (``latest`` = newest non-archived)."""

    name: str
    created_at: datetime
    latest: int | None
    versions: tuple[VersionSummary, ...]
    aliases: Mapping[str, int]
    world_ids: tuple[str, ...]
    spec: str
    #: the skill's tags (``key -> value``, by key)
    tags: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class SkillPage:
    """One page of a listing and the total count matching the filters."""

    data: tuple[Skill, ...]
    count: int


@dataclass(frozen=True)
class TokenInfo:
    """A token's identity and scopes (never its secret)."""

    id: int
    name: str
    scopes: frozenset[str]
    created_at: datetime

    def allows(self, scope: str) -> bool:
        """``admin`` implies ``write`` implies ``read``."""
        rank = {s: i for i, s in enumerate(SCOPES)}
        return any(rank[s] >= rank[scope] for s in self.scopes if s in rank)


@dataclass(frozen=True)
class GcReport:
    """What ``db gc`` removed."""

    blobs_removed: int
    bytes_removed: int
