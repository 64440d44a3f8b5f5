"""Which database errors mean "the database is unavailable, try again later" (stopped,
restarting, unreachable, locked, read-only, too slow) rather than a bug.

The API answers them with 503 and ``Retry-After`` (app/api/errors.py). A write that finds a
SQLite file read-only or unreadable makes the engine drop its pooled connections
(app/db/engine.py): SQLite opens a connection read-only, for good, when the file is not
writable, so those would fail after the file is writable again. (PostgreSQL connections broken
by a restart are caught by the pool's ping before use.)
"""

from __future__ import annotations

import sqlite3

import psycopg
from sqlalchemy import exc as sa_exc

# the driver-level classes: OperationalError covers connection failures, server shutdown,
# statement timeouts, serialization failures and deadlocks (PostgreSQL) and "database is
# locked", "attempt to write a readonly database", "disk I/O error" (SQLite); InterfaceError
# a connection the driver already knows is closed
DRIVER_ERRORS: tuple[type[BaseException], ...] = (
    sqlite3.OperationalError, psycopg.OperationalError, psycopg.InterfaceError,
)
# what SQLAlchemy raises: wrapped driver errors, and a pool that has no connection to give
SQLALCHEMY_ERRORS: tuple[type[BaseException], ...] = (
    sa_exc.OperationalError, sa_exc.InterfaceError, sa_exc.TimeoutError, sa_exc.DBAPIError,
)


def is_unavailable(exc: BaseException) -> bool:
    """True when ``exc`` says the database cannot serve the request now, not that it is wrong."""
    if isinstance(exc, sa_exc.TimeoutError):  # the pool's wait for a connection timed out
        return True
    if isinstance(exc, sa_exc.DBAPIError):
        if exc.connection_invalidated:
            return True
        exc = exc.orig if exc.orig is not None else exc
    return isinstance(exc, DRIVER_ERRORS)


# SQLite result codes after which a new connection can succeed where the pooled ones cannot
_SQLITE_REOPEN_CODES = {sqlite3.SQLITE_READONLY, sqlite3.SQLITE_IOERR, sqlite3.SQLITE_CANTOPEN}


def needs_new_connections(exc: BaseException) -> bool:
    """True when the pooled connections are stuck in the state of the failure (SQLite opened
    read-only, or the file unreadable) and must be replaced by fresh ones."""
    orig = exc.orig if isinstance(exc, sa_exc.DBAPIError) and exc.orig is not None else exc
    code = getattr(orig, "sqlite_errorcode", None) if isinstance(orig, sqlite3.Error) else None
    return code is not None and (code & 0xFF) in _SQLITE_REOPEN_CODES


def describe(exc: BaseException) -> str:
    """A short, key- and password-free reason for the client and the log."""
    orig = exc.orig if isinstance(exc, sa_exc.DBAPIError) and exc.orig is not None else exc
    if isinstance(exc, sa_exc.TimeoutError):
        return "no database connection became free in time"
    if isinstance(orig, sqlite3.OperationalError):
        return f"SQLite: {orig}"  # messages such as "database is locked" carry no secrets
    if isinstance(orig, psycopg.Error):
        sqlstate = getattr(orig, "sqlstate", None)
        # libpq messages name host and port, never the password; the class says enough
        return f"PostgreSQL: {type(orig).__name__}" + (f" (SQLSTATE {sqlstate})" if sqlstate else "")
    return type(orig).__name__
