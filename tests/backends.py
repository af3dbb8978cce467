"""The PostgreSQL test server: whether it answers, and fresh databases on it.

Shared by the database fixtures (``tests/conftest.py``) and by the suites that start a real
server on a database of their own (``tests/attack``).
"""

from __future__ import annotations

import os
import uuid

POSTGRES_URL = os.environ.get(
    "SKILLBANK_TEST_POSTGRES_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test"
)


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
