"""SQLAlchemy models of the work done on compositions (revision 0002).

* :class:`CompositionArtifact`: a file computed for a composition (its policy zip), stored as a
  blob. The foreign key to ``blobs`` is ``RESTRICT`` so that a referenced blob can never be
  deleted behind a composition's back.
* :class:`CompositionJob`: the jobs run for a composition (the newest gives its progress).
* :class:`Validation`: a validation of a composition or of a skill version, and its report.

They share :data:`skillbank.registry.models.Base` and therefore its metadata; like the other
rows they never leave :mod:`skillbank.registry`.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

import sqlalchemy as sa
from sqlalchemy.orm import Mapped, mapped_column

from skillbank.registry.models import Base, JSONType, utcnow

__all__ = ["Base", "CompositionArtifactRow", "CompositionJobRow", "ValidationRow"]


class CompositionArtifactRow(Base):
    """File ``filename`` (role ``policy``) of a composition is the blob ``blob_sha256``."""

    __tablename__ = "composition_artifacts"
    composition_id: Mapped[str] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="CASCADE"), primary_key=True
    )
    role: Mapped[str] = mapped_column(sa.String(32), primary_key=True)
    filename: Mapped[str] = mapped_column(sa.String(64))
    blob_sha256: Mapped[str] = mapped_column(
        sa.ForeignKey("blobs.sha256", ondelete="RESTRICT"), index=True
    )
    size: Mapped[int] = mapped_column(sa.BigInteger)
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class CompositionJobRow(Base):
    """Job ``job_id`` was run for composition ``composition_id``."""

    __tablename__ = "composition_jobs"
    job_id: Mapped[str] = mapped_column(
        sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True
    )
    composition_id: Mapped[str] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="CASCADE"), index=True
    )
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)


class ValidationRow(Base):
    """A validation of exactly one of a composition or a skill version, run by job ``job_id``."""

    __tablename__ = "validations"
    __table_args__ = (
        sa.CheckConstraint("(composition_id IS NULL) <> (version_id IS NULL)", name="one_target"),
    )
    id: Mapped[str] = mapped_column(sa.String(36), primary_key=True)
    job_id: Mapped[str] = mapped_column(sa.ForeignKey("jobs.id", ondelete="CASCADE"), unique=True)
    composition_id: Mapped[str | None] = mapped_column(
        sa.ForeignKey("compositions.id", ondelete="CASCADE"), index=True
    )
    version_id: Mapped[int | None] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="CASCADE"), index=True
    )
    options: Mapped[dict[str, Any]] = mapped_column(JSONType)
    report: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    passed: Mapped[bool | None] = mapped_column(sa.Boolean)
    created_by: Mapped[str | None] = mapped_column(sa.String(128))
    created_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(sa.DateTime(timezone=True), default=utcnow)
