"""Schema migrations (Alembic, configured in code: no ``alembic.ini``)."""

from __future__ import annotations

import functools

import sqlalchemy as sa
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
    with engine.connect() as conn:
        sqlite = conn.dialect.name == "sqlite"
        if sqlite:
            _foreign_keys(conn, on=False)
        try:
            with conn.begin():
                cfg = alembic_config(db)
                cfg.attributes["connection"] = conn
                getattr(command, action)(cfg, revision)
                if sqlite:
                    _check_foreign_keys(conn)
        finally:
            if sqlite:
                _foreign_keys(conn, on=True)


def _foreign_keys(conn: sa.Connection, *, on: bool) -> None:
    """Turn SQLite's foreign key enforcement on or off, outside any transaction.

    A migration that changes a table SQLite cannot ``ALTER`` copies it into a new one and
    drops the old (Alembic's batch mode); the drop would fail on the rows other tables refer
    to. So SQLite's own procedure for such changes is followed: enforcement off, the changes
    in one transaction, ``PRAGMA foreign_key_check`` before the commit, enforcement on.
    """
    driver = conn.connection.driver_connection
    if driver is not None:
        driver.execute(f"PRAGMA foreign_keys={'ON' if on else 'OFF'}")


def _check_foreign_keys(conn: sa.Connection) -> None:
    broken = conn.exec_driver_sql("PRAGMA foreign_key_check").all()
    if broken:
        raise DatabaseError(
            f"the migration leaves {len(broken)} row(s) referring to missing rows "
            f"(first: {tuple(broken[0])})"
        )


def upgrade(db: Database, revision: str = "head") -> None:
    """Migrate the schema up to ``revision``."""
    _run(db, "upgrade", revision)


def downgrade(db: Database, revision: str = "base") -> None:
    """Migrate the schema down to ``revision`` (``base`` drops every table)."""
    _run(db, "downgrade", revision)
