"""skillbank.registry: the database, the blob store and the skill store.

* :class:`Database`: engine + managed sessions (SQLite with WAL, or PostgreSQL).
* :class:`Registry`: skills, versions, aliases, bundles; returns frozen domain values.
* :mod:`skillbank.registry.migrate`: ``upgrade``, ``downgrade``, ``is_at_head``.
* :mod:`skillbank.registry.tokens`: API tokens (hashed secrets with scopes).
"""

from skillbank.registry.admission import Admission, admit
from skillbank.registry.blobs import BlobStore
from skillbank.registry.db import Database, DatabaseError
from skillbank.registry.domain import (
    SCOPES,
    Artifact,
    BlobInfo,
    GcReport,
    Skill,
    SkillPage,
    SkillVersion,
    TokenInfo,
    VersionSummary,
    World,
)
from skillbank.registry.store import Registry

__all__ = [
    "SCOPES",
    "Admission",
    "Artifact",
    "BlobInfo",
    "BlobStore",
    "Database",
    "DatabaseError",
    "GcReport",
    "Registry",
    "Skill",
    "SkillPage",
    "SkillVersion",
    "TokenInfo",
    "VersionSummary",
    "World",
    "admit",
]
