"""Engine and session factories (SQLite embedded, PostgreSQL via psycopg 3) and the MetaData
naming convention shared by the ORM models and the Alembic migrations."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Hashable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, NamedTuple
from weakref import WeakKeyDictionary

import orjson
from sqlalchemy import Engine, MetaData, create_engine, event
from sqlalchemy.engine import Dialect
from sqlalchemy.engine import make_url
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker

log = logging.getLogger("valve_health.db")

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
                echo: bool = False, poolclass=None) -> Engine:
    """An engine for ``url``. On SQLite, ``sqlite_autocheckpoint=False`` stops commits from
    checkpointing the write-ahead log themselves; a :class:`WalCheckpointer` must then do it."""
    url = normalize_url(url)
    extra = {"json_serializer": _json_dumps, "json_deserializer": orjson.loads}
    if poolclass is not None:
        extra["poolclass"] = poolclass
    if make_url(url).get_backend_name() == "sqlite":
        engine = create_engine(url, echo=echo, connect_args={"check_same_thread": False}, **extra)
        _configure_sqlite(engine, sqlite_busy_timeout_ms, sqlite_autocheckpoint)
        return engine
    if poolclass is None:
        extra.update(pool_size=10, max_overflow=20)
    return create_engine(url, echo=echo, pool_pre_ping=True, **extra)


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

    @event.listens_for(engine, "begin")
    def _on_begin(connection) -> None:
        immediate = connection.get_execution_options().get("sqlite_begin_immediate", False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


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
        """One write transaction: committed on success, rolled back on any exception."""
        with self._write() as session, session.begin():
            yield session

    def dispose(self) -> None:
        self.engine.dispose()


class WalCheckpointer:
    """Copies SQLite's write-ahead log back into the database file from a background thread.

    By default SQLite checkpoints inside whichever commit takes the log past 1,000 pages:
    that commit copies ~4 MB and syncs the file, which stalls one request in every few dozen
    by ~25 ms on this project's reference machine. The serving process turns that off
    (``make_engine(..., sqlite_autocheckpoint=False)``) and runs this instead: a PASSIVE
    checkpoint every ``interval_s``, which neither waits for nor blocks readers and writers,
    and one more when it stops. Several processes may each run one; SQLite lets one
    checkpoint run at a time and the others report busy. Processes that don't run one
    (the CLI, tests) keep SQLite's own checkpoints, so the log never grows unattended for
    longer than the server is down.
    """

    def __init__(self, engine: Engine, interval_s: float) -> None:
        if not is_sqlite(engine):
            raise ValueError("WalCheckpointer is for SQLite engines")
        self.engine, self.interval_s = engine, interval_s
        self.checkpoints = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="valve-health-wal-checkpoint", daemon=True)

    def checkpoint(self) -> WalCheckpoint:
        """One PASSIVE checkpoint, on a pooled connection outside any transaction."""
        raw = self.engine.raw_connection()
        try:
            cursor = raw.cursor()
            busy, log_frames, checkpointed = cursor.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
            cursor.close()
        finally:
            raw.close()
        self.checkpoints += 1
        return WalCheckpoint(bool(busy), log_frames, checkpointed)

    def _run(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self.checkpoint()
            except Exception:  # a busy or vanished file must not end the loop: the log would grow
                log.exception("WAL checkpoint failed; retrying in %.1f s", self.interval_s)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        try:
            self.checkpoint()
        except Exception:
            log.exception("final WAL checkpoint failed")


class WalCheckpoint(NamedTuple):
    """What ``PRAGMA wal_checkpoint`` reports: whether it was blocked, frames in the log,
    frames copied into the database file (-1, -1 when the database is not in WAL mode)."""

    busy: bool
    log_frames: int
    checkpointed_frames: int


# -- statements run on the driver's cursor --------------------------------------------------------


class DriverStatement:
    """A Core statement compiled once for a dialect and run on the DB-API cursor of the
    session's connection, inside the session's transaction.

    The SQL text and the value conversions are SQLAlchemy's own (the compiled string with the
    dialect's paramstyle, each column type's bind and result processors), so what is stored
    and read back is identical to executing the statement through SQLAlchemy; what is skipped
    is the per-execution work (cache key, execution context, result wrapping), about 0.15 ms
    a statement, which is most of the database time of a telemetry request. For the hot paths
    only: build the statement with explicit ``bindparam`` names (no expanding IN lists).
    """

    def __init__(self, stmt: Any, dialect: Dialect) -> None:
        compiled = stmt.compile(dialect=dialect)
        self.sql: str = compiled.string
        self.names: list[str] = list(compiled.positiontup or compiled.binds)
        self.positional = compiled.positiontup is not None
        binds = compiled.binds
        self.processors = [(name, p) for name in dict.fromkeys(self.names)
                           if (p := binds[name].type.dialect_impl(dialect).bind_processor(dialect))]
        self.dialect = dialect
        self.columns = list(stmt.selected_columns) if stmt.is_select else []
        self.row_type = NamedTuple("Row", [(c.key, Any) for c in self.columns])  # type: ignore[misc]
        self.result_processors: list[tuple[int, Callable]] | None = None  # from the first result

    def _result_processors(self, description) -> list[tuple[int, Callable]]:
        # a column's result processor may depend on the driver's type code (cursor.description)
        d = self.dialect
        return [(i, p) for i, (c, desc) in enumerate(zip(self.columns, description))
                if (p := c.type.dialect_impl(d).result_processor(d, desc[1]))]

    def _params(self, values: dict[str, Any]) -> Any:
        if self.processors:
            values = dict(values)
            for name, process in self.processors:
                values[name] = process(values[name])
        return [values[n] for n in self.names] if self.positional else values

    def execute_many(self, session: Session, rows: Sequence[dict[str, Any]]) -> None:
        cursor = session.connection().connection.cursor()
        try:
            cursor.executemany(self.sql, [self._params(r) for r in rows])
        finally:
            cursor.close()

    def fetch_all(self, session: Session, values: dict[str, Any]) -> list[Any]:
        cursor = session.connection().connection.cursor()
        try:
            cursor.execute(self.sql, self._params(values))
            rows = cursor.fetchall()
            if self.result_processors is None:
                self.result_processors = self._result_processors(cursor.description)
        finally:
            cursor.close()
        out = []
        for row in rows:
            if self.result_processors:
                row = list(row)
                for i, process in self.result_processors:
                    row[i] = process(row[i])
            out.append(self.row_type._make(row))
        return out


# per dialect instance (an engine's serializers live on its dialect), gone with the engine
_STATEMENTS: WeakKeyDictionary[Dialect, dict[Hashable, DriverStatement]] = WeakKeyDictionary()


def driver_statement(session: Session, key: Hashable, build: Callable[[], Any]) -> DriverStatement:
    """The ``DriverStatement`` for ``key`` on the session's dialect, compiled on first use."""
    dialect = session.get_bind().dialect
    cache = _STATEMENTS.get(dialect)
    if cache is None:
        cache = _STATEMENTS.setdefault(dialect, {})
    stmt = cache.get(key)
    if stmt is None:
        stmt = cache[key] = DriverStatement(build(), dialect)
    return stmt
