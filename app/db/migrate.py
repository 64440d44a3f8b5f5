"""Applying the Alembic migrations under ``migrations/`` from code (serve, migrate, tests)."""

from __future__ import annotations

import fcntl
from functools import lru_cache
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.script import ScriptDirectory

from app.db.engine import normalize_url

ROOT = Path(__file__).resolve().parent.parent.parent
ALEMBIC_INI = ROOT / "alembic.ini"
MIGRATIONS_DIR = ROOT / "migrations"


def alembic_config(database_url: str) -> Config:
    if not MIGRATIONS_DIR.is_dir():
        raise FileNotFoundError(f"Alembic migrations not found at {MIGRATIONS_DIR}")
    config = Config(str(ALEMBIC_INI)) if ALEMBIC_INI.is_file() else Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    # ConfigParser interpolation: a literal % in a password must be doubled
    config.set_main_option("sqlalchemy.url", normalize_url(database_url).replace("%", "%%"))
    return config


def upgrade(database_url: str, revision: str = "head") -> None:
    command.upgrade(alembic_config(database_url), revision)


def downgrade(database_url: str, revision: str = "base") -> None:
    command.downgrade(alembic_config(database_url), revision)


@lru_cache(maxsize=1)
def head_revision() -> str | None:
    """The revision ``upgrade`` brings a database to (read from the migration scripts)."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    return ScriptDirectory.from_config(config).get_current_head()


# pg_advisory_lock key that serializes the processes and hosts migrating one PostgreSQL database
MIGRATION_LOCK_KEY = 0x76682D6D6967  # "vh-mig"


def upgrade_once(database_url: str, *, on_wait=None) -> None:
    """``upgrade`` to head under a lock, so that of several processes or hosts starting at once
    one migrates and the others wait, then find the schema at head and do nothing.

    PostgreSQL: a session advisory lock (released if the holder dies). SQLite: an exclusive
    ``flock`` on ``FILE.migrate-lock`` beside the database file. ``on_wait`` is called once when
    the lock is held by another process.
    """
    from sqlalchemy import pool, text

    from app.db.engine import make_engine

    engine = make_engine(database_url, poolclass=pool.NullPool)
    try:
        if engine.dialect.name == "postgresql":
            with engine.connect() as conn:
                if not conn.execute(text("SELECT pg_try_advisory_lock(:k)"), {"k": MIGRATION_LOCK_KEY}).scalar():
                    if on_wait is not None:
                        on_wait()
                    conn.execute(text("SELECT pg_advisory_lock(:k)"), {"k": MIGRATION_LOCK_KEY})
                conn.commit()
                try:
                    upgrade(database_url)
                finally:
                    conn.execute(text("SELECT pg_advisory_unlock(:k)"), {"k": MIGRATION_LOCK_KEY})
                    conn.commit()
            return
        database = engine.url.database
        if not database or database == ":memory:":
            upgrade(database_url)
            return
        with open(f"{database}.migrate-lock", "a") as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if on_wait is not None:
                    on_wait()
                fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                upgrade(database_url)
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
    finally:
        engine.dispose()
