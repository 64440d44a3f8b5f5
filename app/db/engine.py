"""Engine and session factories (SQLite embedded, PostgreSQL via psycopg 3) and the MetaData
naming convention shared by the ORM models and the Alembic migrations."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

import orjson
from sqlalchemy import Engine, MetaData, create_engine, event
from sqlalchemy import exc as sa_exc
from sqlalchemy.engine import make_url
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker

from app.db.unavailable import needs_new_connections

if TYPE_CHECKING:
    from app.settings import Settings

NAMING_CONVENTION = {
    "ix": "ix_%(table_name)s_%(column_0_N_name)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


def normalize_url(url: str) -> str:
    """``postgresql://`` and ``postgres://`` -> the psycopg 3 driver; anything else unchanged."""
    if url.startswith("postgres://"):
        url = "postgresql://" + url[len("postgres://"):]
    parsed = make_url(url)
    if parsed.drivername == "postgresql":
        parsed = parsed.set(drivername="postgresql+psycopg")
    return parsed.render_as_string(hide_password=False)


def is_sqlite(engine: Engine) -> bool:
    return engine.dialect.name == "sqlite"


def _json_dumps(value) -> str:
    # orjson: several times faster than the standard library on prognosis documents
    return orjson.dumps(value, option=orjson.OPT_SERIALIZE_NUMPY).decode()


def make_engine(url: str, *, sqlite_busy_timeout_ms: int = 30_000, sqlite_autocheckpoint: bool = True,
                connect_timeout_s: float | None = None, statement_timeout_s: float | None = None,
                pool_timeout_s: float = 30.0, echo: bool = False, poolclass=None) -> Engine:
    """An engine for ``url``. On SQLite, ``sqlite_autocheckpoint=False`` stops commits from
    checkpointing the write-ahead log themselves; a :class:`~app.db.checkpointer.WalCheckpointer` must then do it.

    On PostgreSQL, ``connect_timeout_s`` bounds a connection attempt and ``statement_timeout_s``
    every statement (server-side), so a request fails within a bounded time when the server is
    gone or stuck; a pooled connection is pinged before use, so one broken by a restart is
    replaced instead of failing a request.
    """
    url = normalize_url(url)
    extra = {"json_serializer": _json_dumps, "json_deserializer": orjson.loads}
    if poolclass is not None:
        extra["poolclass"] = poolclass
    if make_url(url).get_backend_name() == "sqlite":
        engine = create_engine(url, echo=echo, connect_args={"check_same_thread": False}, **extra)
        _configure_sqlite(engine, sqlite_busy_timeout_ms, sqlite_autocheckpoint)
        return engine
    if poolclass is None:
        extra.update(pool_size=10, max_overflow=20, pool_timeout=pool_timeout_s)
    connect_args = {}
    if connect_timeout_s is not None:
        connect_args["connect_timeout"] = max(1, round(connect_timeout_s))  # libpq: whole seconds
    engine = create_engine(url, echo=echo, pool_pre_ping=True, connect_args=connect_args, **extra)
    if statement_timeout_s:
        _set_statement_timeout(engine, statement_timeout_s)
    return engine


def _set_statement_timeout(engine: Engine, timeout_s: float) -> None:
    # a session setting on each new connection (the URL's own ``options`` stay as they are);
    # committed, or the pool's rollback on return would undo it
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, _record) -> None:
        with dbapi_connection.cursor() as cursor:
            cursor.execute(f"SET statement_timeout = {int(timeout_s * 1000)}")
        dbapi_connection.commit()


def _configure_sqlite(engine: Engine, busy_timeout_ms: int, autocheckpoint: bool) -> None:
    """WAL + busy timeout; transactions emit BEGIN themselves so writers can BEGIN IMMEDIATE.

    pysqlite's own deferred BEGIN lets two writers read the same state and then fail (or lose
    an update) when upgrading to a write lock; taking the write lock at BEGIN serializes them,
    which is what the FOR UPDATE row lock does on PostgreSQL.
    """

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, _record) -> None:
        dbapi_connection.isolation_level = None  # no implicit BEGIN from the driver
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA synchronous=NORMAL")
        if not autocheckpoint:
            cursor.execute("PRAGMA wal_autocheckpoint=0")
        cursor.close()

    path = engine.url.database
    if path and path != ":memory:" and not path.startswith("file:"):
        _discard_read_only_connections(engine, path)

    @event.listens_for(engine, "begin")
    def _on_begin(connection) -> None:
        immediate = connection.get_execution_options().get("sqlite_begin_immediate", False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


def _writable(path: str) -> bool:
    """Whether this process may write the SQLite file and its -wal/-shm companions (a file that
    does not exist yet is created writable). ``access``, never an open: closing any descriptor
    of the file would drop the POSIX locks SQLite holds on it in this process."""
    return all(os.access(name, os.W_OK) for name in (path, f"{path}-wal", f"{path}-shm") if os.path.exists(name))


def _discard_read_only_connections(engine: Engine, path: str) -> None:
    """SQLite opens a connection read-only, for good, when the file is not writable, and while
    any such connection of the process is open, new ones share its read-only view of the
    write-ahead log index. So a connection opened while the file was unwritable is never kept:
    it is closed when it goes back to the pool (and discarded at checkout should one be found),
    and the first write once the file is writable again succeeds, also when reads or the
    worker's heartbeat kept opening connections meanwhile."""

    # checked before and after the open: a file made writable while SQLite opened it would pass a
    # check after the open alone, its connection read-only all the same
    @event.listens_for(engine, "do_connect")
    def _note_before_open(_dialect, record, _cargs, _cparams) -> None:
        record.info["opened_read_only"] = not _writable(path)

    @event.listens_for(engine, "connect")
    def _note_read_only(_dbapi_connection, record) -> None:
        record.info["opened_read_only"] = record.info.get("opened_read_only", False) or not _writable(path)

    @event.listens_for(engine, "checkout")
    def _discard_if_writable_now(_dbapi_connection, record, _proxy) -> None:
        if record.info.get("opened_read_only") and _writable(path):
            raise sa_exc.DisconnectionError("SQLite file writable again; reopening its read-only connection")

    @event.listens_for(engine, "checkin")
    def _close_read_only(_dbapi_connection, record) -> None:
        if record.info.get("opened_read_only"):
            record.invalidate()  # closed now; the next checkout opens a new one


@dataclass
class Database:
    """The engine plus two session factories: ``read()`` and ``write()`` transactions."""

    engine: Engine

    def __post_init__(self) -> None:
        self._read = sessionmaker(self.engine, expire_on_commit=False)
        writer = self.engine.execution_options(sqlite_begin_immediate=True)
        self._write = sessionmaker(writer, expire_on_commit=False)

    @classmethod
    def from_url(cls, url: str, **kwargs) -> "Database":
        return cls(make_engine(url, **kwargs))

    @classmethod
    def from_settings(cls, settings: "Settings", **kwargs) -> "Database":
        """The service's database with the timeouts of its settings."""
        return cls.from_url(settings.database_url, sqlite_busy_timeout_ms=settings.sqlite_busy_timeout_ms,
                            connect_timeout_s=settings.database_connect_timeout_s,
                            statement_timeout_s=settings.database_statement_timeout_s,
                            pool_timeout_s=settings.database_pool_timeout_s, **kwargs)

    @property
    def dialect(self) -> str:
        return self.engine.dialect.name

    @contextmanager
    def read(self) -> Iterator[Session]:
        """A read-only transaction (rolled back at the end)."""
        with self._read() as session:
            try:
                yield session
            finally:
                session.rollback()

    @contextmanager
    def write(self) -> Iterator[Session]:
        """One write transaction: committed on success, rolled back on any exception.

        A failure that leaves the pooled connections unusable (a SQLite file found read-only)
        replaces the pool, so the next request opens fresh connections and succeeds once the
        file is writable again (app/db/unavailable.py).
        """
        try:
            with self._write() as session, session.begin():
                yield session
        except Exception as exc:
            if needs_new_connections(exc):
                self.engine.dispose()  # checked-out connections close as they come back
            raise

    def dispose(self) -> None:
        self.engine.dispose()
