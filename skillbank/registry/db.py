"""Engines and managed sessions for SQLite and PostgreSQL.

SQLite gets WAL (readers never block the writer), enforced foreign keys and a busy timeout;
write sessions start with ``BEGIN IMMEDIATE`` so that two writers never both hold a read
snapshot and then deadlock on the upgrade to a write lock (SQLite would answer ``database is
locked`` at once, whatever the busy timeout). Read sessions use a plain deferred ``BEGIN``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import Engine
from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError
from sqlalchemy.orm import Session, sessionmaker
from sqlalchemy.pool import StaticPool

from skillbank.errors import ConflictError, DatabaseError

T = TypeVar("T")

logger = logging.getLogger(__name__)

_WRITE_OPTION = "skillbank_write"
_AUTOCOMMIT_OPTION = "skillbank_autocommit"

__all__ = ["Database", "DatabaseError"]


def _configure_sqlite(engine: Engine, busy_timeout_ms: int, memory: bool) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # take transaction control away from the sqlite3 module (see SQLAlchemy's SQLite docs)
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        if not memory:
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: sa.Connection) -> None:
        options = conn.get_execution_options()
        if options.get(_AUTOCOMMIT_OPTION, False):
            return  # each statement its own transaction (Database.read)
        write = options.get(_WRITE_OPTION, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if write else "BEGIN")


#: A connection of the event loop's pool idle this long (seconds) is pinged before its reuse.
LOOP_PING_AFTER_IDLE_S = 1.0


def _ping_after_idle(engine: Engine) -> None:
    """Ping a connection at checkout only when it sat idle in the pool (a server's own pool).

    ``pool_pre_ping`` pings at every checkout: a second round trip on every one-statement read
    of the event loop. A connection that a busy loop handed back milliseconds ago is alive; one
    that sat idle (through a database restart, a proxy's idle timeout) is pinged, and when the
    ping fails the pool replaces it before the read runs, as ``pool_pre_ping`` would.
    """

    @event.listens_for(engine, "checkin")
    def _on_checkin(_dbapi_connection: Any, record: Any) -> None:
        if record is not None:
            record.info["checked_in"] = time.monotonic()

    @event.listens_for(engine, "checkout")
    def _on_checkout(dbapi_connection: Any, record: Any, _proxy: Any) -> None:
        since = record.info.pop("checked_in", None)
        if since is None or time.monotonic() - since < LOOP_PING_AFTER_IDLE_S:
            return  # just connected, or just used
        try:
            engine.dialect.do_ping(dbapi_connection)
        except Exception as exc:  # whatever the driver raises for a dead connection
            raise sa.exc.DisconnectionError(f"pooled connection is dead: {exc}") from exc


class Database:
    """One database: an engine, managed read and write sessions."""

    def __init__(self, url: str, *, busy_timeout_ms: int = 30_000, echo: bool = False) -> None:
        self.url = sa.make_url(url)
        self.dialect = self.url.get_backend_name()
        kwargs: dict[str, Any] = {"echo": echo}
        memory = False
        if self.dialect == "sqlite":
            memory = self.url.database in (None, "", ":memory:")
            kwargs["connect_args"] = {"check_same_thread": False, "timeout": busy_timeout_ms / 1e3}
            if memory:
                kwargs["poolclass"] = StaticPool
        else:
            kwargs.update(pool_pre_ping=True, pool_size=10, max_overflow=40)
        self.engine = sa.create_engine(self.url, **kwargs)
        if self.dialect == "sqlite":
            _configure_sqlite(self.engine, busy_timeout_ms, memory)
        self._reader = sessionmaker(self.engine, expire_on_commit=False)
        self._writer = sessionmaker(
            self.engine.execution_options(**{_WRITE_OPTION: True}), expire_on_commit=False
        )
        # Reads made in the event loop (Database.read) take their connection from a pool of
        # their own: no thread-pool route holding the shared pool's connections can make the
        # loop wait for one (a loop makes one read at a time; the overflow serves the threads
        # that call the same read).
        if memory:
            self._loop_engine = self.engine  # one in-memory database: one connection
        else:
            loop_kwargs = {**kwargs, "pool_size": 2, "max_overflow": 8}
            # pinged only after idling (_ping_after_idle), not at every checkout
            loop_kwargs.pop("pool_pre_ping", None)
            self._loop_engine = sa.create_engine(self.url, **loop_kwargs)
            if self.dialect == "sqlite":
                _configure_sqlite(self._loop_engine, busy_timeout_ms, memory)
            else:
                _ping_after_idle(self._loop_engine)
        if self.dialect == "sqlite":
            # the driver is in autocommit mode already (see _configure_sqlite); SQLAlchemy's
            # AUTOCOMMIT level would hand transactions back to the sqlite3 module on return
            self._autocommit = self._loop_engine.execution_options(**{_AUTOCOMMIT_OPTION: True})
        else:
            self._autocommit = self._loop_engine.execution_options(isolation_level="AUTOCOMMIT")

    @property
    def is_sqlite(self) -> bool:
        """Whether this is the embedded SQLite backend."""
        return self.dialect == "sqlite"

    @contextmanager
    def session(self, *, write: bool = False) -> Iterator[Session]:
        """A session that commits on success and rolls back on any error.

        Integrity errors that escape the caller become :class:`ConflictError`; an unreachable
        database becomes :class:`DatabaseError`.
        """
        session = (self._writer if write else self._reader)()
        try:
            yield session
            session.commit()
        except IntegrityError as exc:
            session.rollback()
            raise ConflictError(f"conflicting change: {exc.orig}") from exc
        except OperationalError as exc:
            session.rollback()
            raise DatabaseError(f"database error: {exc.orig}") from exc
        except BaseException:
            session.rollback()
            raise
        finally:
            session.close()

    def read(self, statement: Callable[[sa.Connection], T]) -> T:
        """``statement(conn)`` on a connection for one-statement reads, without an ORM
        session's overhead.

        The connection runs in autocommit mode: each statement is its own transaction (it sees
        one snapshot), and none is begun or ended around it (no ``BEGIN``, no ``ROLLBACK``:
        round trips saved). A read that finds its pooled connection dead (a database restart
        within :data:`LOOP_PING_AFTER_IDLE_S` of the connection's last use, which no ping
        catches) runs once more on a new one: a read changes nothing, so running it again is
        safe. An unreachable database becomes :class:`DatabaseError`.
        """
        try:
            try:
                return self._read_once(statement)
            except DBAPIError as exc:
                if not exc.connection_invalidated:
                    raise
            return self._read_once(statement)  # the pool has dropped the dead connection
        except OperationalError as exc:
            raise DatabaseError(f"database error: {exc.orig}") from exc

    def _read_once(self, statement: Callable[[sa.Connection], T]) -> T:
        with self._autocommit.connect() as conn:
            return statement(conn)

    def ping(self) -> None:
        """Raise :class:`DatabaseError` unless the database answers."""
        try:
            with self.engine.connect() as conn:
                conn.execute(sa.text("SELECT 1"))
        except sa.exc.SQLAlchemyError as exc:
            raise DatabaseError(f"database unreachable: {exc}") from exc

    def dispose(self) -> None:
        """Close every pooled connection."""
        self.engine.dispose()
        if self._loop_engine is not self.engine:
            self._loop_engine.dispose()
