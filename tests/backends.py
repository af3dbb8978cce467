"""The PostgreSQL test server: whether it answers, and fresh databases on it; fresh databases
brought to head cheaply.

Shared by the database fixtures (``tests/conftest.py``) and by the suites that start a real
server on a database of their own (``tests/attack``).
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import uuid

POSTGRES_URL = os.environ.get(
    "SKILLBANK_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)


def index_names(engine: object) -> set[tuple[str, str]]:
    """Every ``(table, index name)`` of the database behind ``engine``."""
    import sqlalchemy as sa

    inspector = sa.inspect(engine)
    return {
        (table, str(ix["name"]))
        for table in inspector.get_table_names()
        for ix in inspector.get_indexes(table)
    }


def postgres_available() -> bool:
    """Whether the PostgreSQL test server answers."""
    import sqlalchemy as sa

    try:
        engine = sa.create_engine(POSTGRES_URL)
        with engine.connect():
            pass
        engine.dispose()
    except Exception:
        return False
    return True


def fresh_database_name(purpose: str = "test") -> str:
    """A database name no other test (nor xdist worker) uses."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    return f"skillbank_{purpose}_{worker}_{uuid.uuid4().hex[:10]}"


def create_pg_database(name: str) -> str:
    """Create database ``name`` on the test server; its URL."""
    import sqlalchemy as sa

    admin = sa.create_engine(POSTGRES_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(sa.text(f'CREATE DATABASE "{name}"'))
    admin.dispose()
    return str(sa.make_url(POSTGRES_URL).set(database=name).render_as_string(hide_password=False))


def drop_pg_database(name: str) -> None:
    """Drop database ``name`` (its connections too)."""
    import sqlalchemy as sa

    admin = sa.create_engine(POSTGRES_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(sa.text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    admin.dispose()


def empty_pg_database(name: str) -> None:
    """Empty database ``name`` as a new one is: the connections left to it ended, every schema
    dropped and ``public`` made again as PostgreSQL makes it."""
    import sqlalchemy as sa

    admin = sa.create_engine(POSTGRES_URL, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(
            sa.text(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity"
                " WHERE datname = :name AND pid <> pg_backend_pid()"
            ),
            {"name": name},
        )
    admin.dispose()
    url = sa.make_url(POSTGRES_URL).set(database=name)
    engine = sa.create_engine(url)
    with engine.begin() as conn:
        schemas = conn.execute(
            sa.text(
                "SELECT nspname FROM pg_namespace"
                " WHERE nspname <> 'information_schema' AND nspname NOT LIKE 'pg\\_%'"
            )
        ).scalars()
        for schema in list(schemas):
            conn.execute(sa.text(f'DROP SCHEMA "{schema}" CASCADE'))
        conn.execute(sa.text("CREATE SCHEMA public AUTHORIZATION pg_database_owner"))
        conn.execute(sa.text("GRANT USAGE ON SCHEMA public TO PUBLIC"))
    engine.dispose()


class DatabasePool:
    """One process' databases on the test server, emptied and reused from test to test.

    ``DROP DATABASE`` waits for a checkpoint (seconds on a busy disk) and ``CREATE DATABASE``
    copies a template, so a database handed back is emptied (:func:`empty_pg_database`) for
    the next test instead; :meth:`close` drops them all.
    """

    def __init__(self) -> None:
        self.free: list[str] = []
        self.made: list[str] = []

    def take(self) -> tuple[str, str]:
        """(name, URL) of an empty database no other test holds."""
        import sqlalchemy as sa

        if self.free:
            name = self.free.pop()
            url = sa.make_url(POSTGRES_URL).set(database=name)
            return name, str(url.render_as_string(hide_password=False))
        name = fresh_database_name()
        url_text = create_pg_database(name)
        self.made.append(name)
        return name, url_text

    def give_back(self, name: str) -> None:
        """Empty ``name`` for the next test; one that cannot be emptied is dropped."""
        try:
            empty_pg_database(name)
        except Exception:
            self.made.remove(name)
            drop_pg_database(name)
            raise
        self.free.append(name)

    def close(self) -> None:
        """Drop every database of the pool."""
        for name in self.made:
            drop_pg_database(name)
        self.made, self.free = [], []


_SQLITE_AT_HEAD: list[str] = []


def _sqlite_at_head() -> str:
    """A SQLite registry this process migrated to head once (in a directory removed at exit)."""
    if not _SQLITE_AT_HEAD:
        from skillbank.registry import Database, migrate

        directory = tempfile.mkdtemp(prefix="skillbank-at-head-")
        atexit.register(shutil.rmtree, directory, ignore_errors=True)
        path = os.path.join(directory, "registry.db")
        db = Database(f"sqlite:///{path}")
        migrate.upgrade(db)
        db.dispose()
        _SQLITE_AT_HEAD.append(path)
    return _SQLITE_AT_HEAD[0]


def migrate_fresh(url: str) -> None:
    """Bring the fresh database at ``url`` to the head revision.

    A SQLite file not made yet becomes a copy (sqlite's backup) of one migrated once per
    process, since migrating costs a second or more a database on a busy machine; any other
    database is migrated.
    """
    import sqlite3

    import sqlalchemy as sa

    from skillbank.registry import Database, migrate

    made = sa.make_url(url)
    target = made.database
    if made.get_backend_name() == "sqlite" and target and not os.path.exists(target):
        source, copy = sqlite3.connect(_sqlite_at_head()), sqlite3.connect(target)
        try:
            source.backup(copy)
        finally:
            source.close()
            copy.close()
        return
    db = Database(url)
    try:
        migrate.upgrade(db)
    finally:
        db.dispose()
