"""SQLAlchemy models of the registry (typed, every constraint named).

These rows never leave :mod:`skillbank.registry`: the store converts them to frozen domain
objects. The schema is created and changed only by the Alembic migrations in
``skillbank/migrations`` (``skillbank db upgrade``); ``metadata`` here is what they are
checked against.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.dialects.postgresql import JSONB
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

NAMING_CONVENTION = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

JSONType = sa.JSON().with_variant(JSONB(), "postgresql")
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")


def utcnow() -> datetime:
    """Timezone-aware now (UTC)."""
    return datetime.now(UTC)


def only_on(dialect: str, index: sa.Index) -> sa.Index:
    """``index`` made on databases of ``dialect`` alone (its ``ddl_if``), and marked so
    (``info["dialect"]``) for :func:`compared_on`."""
    index.info["dialect"] = dialect
    return index.ddl_if(dialect=dialect)


def compared_on(dialect: str) -> Callable[[Any, str | None, str, bool, Any], bool]:
    """Alembic's ``include_object`` for a schema comparison on ``dialect``: a model's index
    made on another dialect only (:func:`only_on`) is not expected there."""

    def include(obj: Any, name: str | None, type_: str, reflected: bool, compare_to: Any) -> bool:
        wanted = getattr(obj, "info", {}).get("dialect") if not reflected else None
        return wanted is None or wanted == dialect

    return include


class Base(DeclarativeBase):
    """Declarative base with the naming convention on its metadata."""

    metadata = sa.MetaData(naming_convention=NAMING_CONVENTION)


class WorldRow(Base):
    """A world skills are trained in, with the state signature specs are checked against,
    as the server last knew it: its definition (``WorldDefinition.to_json()``), world
    fingerprint and package versions."""

    __tablename__ = "worlds"
    id: Mapped[str] = mapped_column(sa.String(128), primary_key=True)
    signature: Mapped[dict[str, Any]] = mapped_column(JSONType)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    definition: Mapped[dict[str, Any]] = mapped_column(JSONType)
    world_fingerprint: Mapped[str] = mapped_column(sa.String(64))
    package_versions: Mapped[dict[str, Any]] = mapped_column(JSONType)


class SkillRow(Base):
    """A skill name; ``next_version`` is the per-name counter versions are drawn from."""

    __tablename__ = "skills"
    __table_args__ = (sa.Index("ix_skills_created_at", "created_at"),)
    id: Mapped[int] = mapped_column(sa.Integer, primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(64), unique=True)
    next_version: Mapped[int] = mapped_column(sa.Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class VersionRow(Base):
    """One immutable registered version of a skill."""

    __tablename__ = "skill_versions"
    __table_args__ = (
        sa.UniqueConstraint("skill_id", "version"),
        sa.CheckConstraint("version >= 1", name="version_positive"),
        sa.Index("ix_skill_versions_world_id_fingerprint", "world_id", "fingerprint"),
        # the search's filters (revision 0007): each with skill_id, so that the skills of a
        # filter are read from the index alone, not from the (wide) version rows
        sa.Index("ix_skill_versions_world_id_skill_id", "world_id", "skill_id"),
        sa.Index("ix_skill_versions_fingerprint_skill_id", "fingerprint", "skill_id"),
        sa.Index("ix_skill_versions_world_fingerprint_skill_id", "world_fingerprint", "skill_id"),
        sa.Index("ix_skill_versions_created_by_skill_id", "created_by", "skill_id"),
        # revision 0009: a tagged version's skill read from the index, not the row; and on
        # SQLite the specs ``q`` searches read from a narrow covering index (PostgreSQL caps
        # a B-tree entry below a spec's 4,000 characters)
        sa.Index("ix_skill_versions_id_skill_id", "id", "skill_id"),
        only_on(
            "sqlite", sa.Index("ix_skill_versions_skill_id_spec_text", "skill_id", "spec_text")
        ),
    )
    id: Mapped[int] = mapped_column(sa.Integer, primary_key=True)
    skill_id: Mapped[int] = mapped_column(sa.ForeignKey("skills.id", ondelete="RESTRICT"))
    version: Mapped[int] = mapped_column(sa.Integer)
    version_label: Mapped[str] = mapped_column(sa.String(128), default="")
    spec_text: Mapped[str] = mapped_column(sa.Text)
    canonical_spec: Mapped[str] = mapped_column(sa.Text)
    fspa: Mapped[dict[str, Any]] = mapped_column(JSONType)
    world_id: Mapped[str] = mapped_column(sa.ForeignKey("worlds.id", ondelete="RESTRICT"))
    observation_space: Mapped[dict[str, Any]] = mapped_column(JSONType)
    action_space: Mapped[dict[str, Any]] = mapped_column(JSONType)
    algorithm: Mapped[str] = mapped_column(sa.String(64))
    config: Mapped[dict[str, Any]] = mapped_column(JSONType)
    discount: Mapped[float] = mapped_column(sa.Float)
    reward_mode: Mapped[str] = mapped_column(sa.String(64))
    critic_kind: Mapped[str] = mapped_column(sa.String(64))
    critic_arch: Mapped[dict[str, Any]] = mapped_column(JSONType)
    actor_kind: Mapped[str | None] = mapped_column(sa.String(64))
    actor_arch: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    training_record: Mapped[dict[str, Any]] = mapped_column(JSONType)
    bundle_sha256: Mapped[str] = mapped_column(sa.String(64), index=True)
    bundle_size: Mapped[int] = mapped_column(sa.BigInteger)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    created_by: Mapped[str | None] = mapped_column(sa.String(128))
    archived: Mapped[bool] = mapped_column(sa.Boolean, default=False)
    # sha256 of the spec's canonical minimal automaton (skillbank.automata.language)
    fingerprint: Mapped[str] = mapped_column(sa.String(64))
    # the world as the bundle recorded it (skillbank.worlds.World.fingerprint), the versions
    # of its packages, and what registration accepted about them (a list of warnings)
    world_fingerprint: Mapped[str] = mapped_column(sa.String(64))
    world_package_versions: Mapped[dict[str, Any]] = mapped_column(JSONType)
    world_warnings: Mapped[list[dict[str, Any]]] = mapped_column(JSONType)
    # where the version came from (revision 0005): {"method": "train" | "fine_tune" |
    # "register", "request" | "command": ..., "composition": ..., "components": [...], ...}
    lineage: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    # the composition it was fine-tuned from, if any (a composition lists these)
    finetuned_from: Mapped[str | None] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="RESTRICT"), index=True
    )


class VersionPredicateRow(Base):
    """A predicate a version's spec uses (for ``GET /skills?predicate=``)."""

    __tablename__ = "version_predicates"
    version_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="CASCADE"), primary_key=True
    )
    predicate: Mapped[str] = mapped_column(sa.String(128), primary_key=True, index=True)


class AliasRow(Base):
    """A user-set name for a version of a skill (``latest`` is implicit, never stored)."""

    __tablename__ = "aliases"
    skill_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skills.id", ondelete="CASCADE"), primary_key=True
    )
    alias: Mapped[str] = mapped_column(sa.String(64), primary_key=True)
    version_id: Mapped[int] = mapped_column(sa.ForeignKey("skill_versions.id", ondelete="CASCADE"))
    updated_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class TagRow(Base):
    """A key/value tag on a version."""

    __tablename__ = "tags"
    __table_args__ = (sa.Index("ix_tags_key_value", "key", "value"),)
    version_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="CASCADE"), primary_key=True
    )
    key: Mapped[str] = mapped_column(sa.String(64), primary_key=True)
    value: Mapped[str] = mapped_column(sa.String(256))


class SkillTagRow(Base):
    """A key/value tag on a skill (revision 0007)."""

    __tablename__ = "skill_tags"
    __table_args__ = (sa.Index("ix_skill_tags_key_value", "key", "value"),)
    skill_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skills.id", ondelete="CASCADE"), primary_key=True
    )
    key: Mapped[str] = mapped_column(sa.String(64), primary_key=True)
    value: Mapped[str] = mapped_column(sa.String(256))


class BlobRow(Base):
    """Content-addressed bytes; the content lives in :class:`BlobChunk` rows."""

    __tablename__ = "blobs"
    sha256: Mapped[str] = mapped_column(sa.String(64), primary_key=True)
    size: Mapped[int] = mapped_column(sa.BigInteger)
    crc32: Mapped[int] = mapped_column(sa.BigInteger)
    chunk_size: Mapped[int] = mapped_column(sa.Integer)
    n_chunks: Mapped[int] = mapped_column(sa.Integer)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    # refreshed when an upload reuses the blob, so that `db gc` spares it during the upload
    touched_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class BlobChunkRow(Base):
    """Chunk ``seq`` of a blob, with its own sha256 so that partial reads are checked too."""

    __tablename__ = "blob_chunks"
    blob_sha256: Mapped[str] = mapped_column(
        sa.ForeignKey("blobs.sha256", ondelete="CASCADE"), primary_key=True
    )
    seq: Mapped[int] = mapped_column(sa.Integer, primary_key=True)
    digest: Mapped[str] = mapped_column(sa.String(64))
    data: Mapped[bytes] = mapped_column(sa.LargeBinary)


class VersionArtifactRow(Base):
    """The file ``filename`` of a version's bundle is the blob ``blob_sha256``."""

    __tablename__ = "version_artifacts"
    version_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="CASCADE"), primary_key=True
    )
    role: Mapped[str] = mapped_column(sa.String(32), primary_key=True)
    filename: Mapped[str] = mapped_column(sa.String(64))
    blob_sha256: Mapped[str] = mapped_column(
        sa.ForeignKey("blobs.sha256", ondelete="RESTRICT"), index=True
    )


class TokenRow(Base):
    """An API token, stored as the sha256 of its secret."""

    __tablename__ = "tokens"
    id: Mapped[int] = mapped_column(sa.Integer, primary_key=True)
    name: Mapped[str] = mapped_column(sa.String(128), default="")
    token_hash: Mapped[str] = mapped_column(sa.String(64), unique=True)
    scopes: Mapped[str] = mapped_column(sa.String(64))
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    revoked: Mapped[bool] = mapped_column(sa.Boolean, default=False)


class CompositionRow(Base):
    """A composition query over skill versions and what was computed for it."""

    __tablename__ = "compositions"
    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True)
    formula: Mapped[str] = mapped_column(sa.Text)
    # the normalised query + method + options: equal keys are the same composition
    canonical_key: Mapped[str] = mapped_column(sa.String(512), unique=True)
    method: Mapped[str] = mapped_column(sa.String(32))
    options: Mapped[dict[str, Any]] = mapped_column(JSONType)
    status: Mapped[str] = mapped_column(sa.String(16), default="pending")
    product_fspa: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    # asked for by specification: the spec, world, chosen query and equivalence proof
    by_spec: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    results: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    error: Mapped[str | None] = mapped_column(sa.Text)
    created_by: Mapped[str | None] = mapped_column(sa.String(128))
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    # the composition this one composed again (``POST .../recompose``; revision 0005)
    recomposed_from: Mapped[str | None] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="RESTRICT"), index=True
    )


class CompositionOperandRow(Base):
    """Operand ``position`` of a composition is a skill version."""

    __tablename__ = "composition_operands"
    composition_id: Mapped[str] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="CASCADE"), primary_key=True
    )
    position: Mapped[int] = mapped_column(sa.Integer, primary_key=True)
    version_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="RESTRICT"), index=True
    )
    # the operand as the request wrote it (``name``, ``name@alias``, ``name@3``; revision
    # 0005), space-separated when several references resolved to this version and became one
    # component: NULL for compositions stored before, whose references were not kept
    reference: Mapped[str | None] = mapped_column(sa.String(200))


class JobRow(Base):
    """Background work (training, extraction, validation) and its progress."""

    __tablename__ = "jobs"
    __table_args__ = (
        sa.CheckConstraint(
            "status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')",
            name="status_known",
        ),
        sa.CheckConstraint("progress >= 0 AND progress <= 1", name="progress_fraction"),
        sa.Index("ix_jobs_status_created_at", "status", "created_at"),
    )
    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True)
    kind: Mapped[str] = mapped_column(sa.String(32))
    status: Mapped[str] = mapped_column(sa.String(16), default="queued")
    progress: Mapped[float] = mapped_column(sa.Float, default=0.0)
    message: Mapped[str] = mapped_column(sa.Text, default="")
    payload: Mapped[dict[str, Any]] = mapped_column(JSONType)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    error: Mapped[str | None] = mapped_column(sa.Text)
    worker_id: Mapped[str | None] = mapped_column(sa.String(128))
    heartbeat_at: Mapped[datetime | None] = mapped_column(sa.DateTime(timezone=True))
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(sa.DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(sa.DateTime(timezone=True))
    updated_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


def load_models() -> sa.MetaData:
    """Import every ``*models`` module of :mod:`skillbank.registry`; the complete metadata.

    Later work keeps its tables in sibling modules (``work_models.py``) on the same ``Base``;
    migrations and schema checks need all of them registered.
    """
    import skillbank.registry as package  # noqa: PLC0415 (a cycle: the package imports this module)

    for module in pkgutil.iter_modules(package.__path__):
        if module.name.endswith("models"):
            importlib.import_module(f"{package.__name__}.{module.name}")
    return Base.metadata
