"""SQLAlchemy model of the residual index (revision 0006).

:class:`VersionResidualRow`: one state of a version's FSPA, with its residual fingerprint
(:func:`skillbank.automata.residual.residual_fingerprint`: what remains to be satisfied from
the state, and whether the state accepts). Indexed by fingerprint, so that a state of a new
spec's automaton finds the stored versions having a state that behaves alike (theory sec. 8).

It shares :data:`skillbank.registry.models.Base`; like the other rows it never leaves
:mod:`skillbank.registry`.
"""

from __future__ import annotations

import sqlalchemy as sa
from sqlalchemy.orm import Mapped, mapped_column

from skillbank.registry.models import Base

__all__ = ["VersionResidualRow"]


class VersionResidualRow(Base):
    """State ``state`` of a version's FSPA has the residual fingerprint ``fingerprint``."""

    __tablename__ = "version_residuals"
    version_id: Mapped[int] = mapped_column(
        sa.ForeignKey("skill_versions.id", ondelete="CASCADE"), primary_key=True
    )
    state: Mapped[int] = mapped_column(sa.Integer, primary_key=True)
    fingerprint: Mapped[str] = mapped_column(sa.String(64), index=True)
    accepting: Mapped[bool] = mapped_column(sa.Boolean)
