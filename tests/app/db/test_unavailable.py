"""Which database errors are outages (503) and which are bugs (500), from real failures of
both drivers; the statement timeout that bounds a request on PostgreSQL."""

from __future__ import annotations

import sqlite3

import pytest
import sqlalchemy as sa

from app.db.engine import make_engine
from app.db.unavailable import describe, is_unavailable, needs_new_connections


def _raised(engine, sql: str) -> Exception:
    with pytest.raises(Exception) as info:
        with engine.begin() as conn:
            conn.execute(sa.text(sql))
    return info.value


def test_sqlite_read_only_and_locked_are_outages_a_constraint_is_not(tmp_path):
    path = tmp_path / "x.db"
    with sqlite3.connect(path) as setup:
        setup.execute("CREATE TABLE t (k INTEGER PRIMARY KEY)")
        setup.execute("INSERT INTO t VALUES (1)")
    read_only = sa.create_engine(f"sqlite:///file:{path}?mode=ro&uri=true")
    exc = _raised(read_only, "INSERT INTO t VALUES (2)")
    assert is_unavailable(exc) and needs_new_connections(exc)
    assert describe(exc) == "SQLite: attempt to write a readonly database"

    engine = make_engine(f"sqlite:///{path}", sqlite_busy_timeout_ms=50)
    locker = sqlite3.connect(path, isolation_level=None)
    locker.execute("BEGIN EXCLUSIVE")
    try:
        writer = engine.execution_options(sqlite_begin_immediate=True)
        exc = _raised(writer, "INSERT INTO t VALUES (3)")
        assert is_unavailable(exc) and not needs_new_connections(exc)
        assert describe(exc) == "SQLite: database is locked"
    finally:
        locker.execute("ROLLBACK")
        locker.close()

    exc = _raised(engine, "INSERT INTO t VALUES (1)")  # a duplicate key is a bug to report, not an outage
    assert isinstance(exc, sa.exc.IntegrityError)
    assert not is_unavailable(exc) and not needs_new_connections(exc)
    read_only.dispose()
    engine.dispose()


def test_postgres_statement_timeout_bounds_a_statement(postgres_url):
    engine = make_engine(postgres_url, statement_timeout_s=0.2, connect_timeout_s=2)
    try:
        exc = _raised(engine, "SELECT pg_sleep(5)")
        assert is_unavailable(exc) and not needs_new_connections(exc)
        assert describe(exc) == "PostgreSQL: QueryCanceled (SQLSTATE 57014)"
        with engine.connect() as conn:  # the setting survives the pool's rollback
            assert conn.execute(sa.text("SHOW statement_timeout")).scalar() == "200ms"
    finally:
        engine.dispose()


def test_postgres_refused_connection_is_an_outage_and_names_no_password():
    from bench.processes import free_port

    engine = make_engine(f"postgresql://u:s3cret@127.0.0.1:{free_port()}/x", connect_timeout_s=1)
    try:
        exc = _raised(engine, "SELECT 1")
        assert is_unavailable(exc)
        assert describe(exc) == "PostgreSQL: OperationalError" and "s3cret" not in describe(exc)
    finally:
        engine.dispose()
