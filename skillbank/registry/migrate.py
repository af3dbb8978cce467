"""Schema migrations (Alembic, configured in code: no ``alembic.ini``)."""

from __future__ import annotations

import functools

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory

from skillbank.registry.db import Database, DatabaseError

SCRIPT_LOCATION = "skillbank:migrations"


def alembic_config(db: Database | None = None) -> Config:
    """An Alembic config pointing at the packaged migrations (and ``db``'s URL)."""
    cfg = Config()
    cfg.set_main_option("script_location", SCRIPT_LOCATION)
    if db is not None:
        url = db.url.render_as_string(hide_password=False).replace("%", "%%")
        cfg.set_main_option("sqlalchemy.url", url)
    return cfg


@functools.cache
def head_revision() -> str:
    """The newest revision the packaged migrations know (read once a process: the packaged
    scripts do not change under it, and reading them costs milliseconds per health check)."""
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    if head is None:
        raise DatabaseError("no migrations are packaged")
    return head


def current_revision(db: Database) -> str | None:
    """The revision the database is at (None when it has no schema yet)."""
    with db.engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def is_at_head(db: Database) -> bool:
    """Whether the schema is exactly the packaged head."""
    return current_revision(db) == head_revision()


def _run(db: Database, action: str, revision: str) -> None:
    engine = db.engine.execution_options(skillbank_write=True)
    with engine.begin() as conn:
        cfg = alembic_config(db)
        cfg.attributes["connection"] = conn
        getattr(command, action)(cfg, revision)


def upgrade(db: Database, revision: str = "head") -> None:
    """Migrate the schema up to ``revision``."""
    _run(db, "upgrade", revision)


def downgrade(db: Database, revision: str = "base") -> None:
    """Migrate the schema down to ``revision`` (``base`` drops every table)."""
    _run(db, "downgrade", revision)
