"""``upgrade_once``: of processes starting together one migrates and the others wait for it
(PostgreSQL advisory lock, an flock beside a SQLite file), then find the schema at head."""

from __future__ import annotations

import fcntl
import threading

import sqlalchemy as sa
from sqlalchemy import pool

from app.db.engine import make_engine
from app.db.migrate import MIGRATION_LOCK_KEY, head_revision, upgrade_once
from tests.app.db.test_migrate import fresh_url  # noqa: F401  (fixture)


def _revision(url: str) -> str | None:
    engine = make_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as conn:
            if not sa.inspect(conn).has_table("alembic_version"):
                return None
            return conn.execute(sa.text("SELECT version_num FROM alembic_version")).scalar()
    finally:
        engine.dispose()


class _HeldLock:
    """The migration lock, held as another starting process would hold it."""

    def __init__(self, url: str) -> None:
        self.engine = make_engine(url, poolclass=pool.NullPool)
        if self.engine.dialect.name == "postgresql":
            self.conn = self.engine.connect()
            self.conn.execute(sa.text("SELECT pg_advisory_lock(:k)"), {"k": MIGRATION_LOCK_KEY})
            self.conn.commit()
        else:
            self.file = open(f"{self.engine.url.database}.migrate-lock", "a")
            fcntl.flock(self.file, fcntl.LOCK_EX)

    def release(self) -> None:
        if self.engine.dialect.name == "postgresql":
            self.conn.execute(sa.text("SELECT pg_advisory_unlock(:k)"), {"k": MIGRATION_LOCK_KEY})
            self.conn.close()
        else:
            fcntl.flock(self.file, fcntl.LOCK_UN)
            self.file.close()
        self.engine.dispose()


def test_a_second_process_waits_for_the_lock_then_finds_the_schema_at_head(fresh_url):  # noqa: F811
    held = _HeldLock(fresh_url)
    waiting = threading.Event()
    errors: list[BaseException] = []

    def start() -> None:
        try:
            upgrade_once(fresh_url, on_wait=waiting.set)
        except BaseException as exc:  # reported by the assertion below
            errors.append(exc)

    thread = threading.Thread(target=start)
    thread.start()
    try:
        assert waiting.wait(30), "upgrade_once did not notice the held lock"
        thread.join(1.0)
        assert thread.is_alive() and _revision(fresh_url) is None  # it waits; nothing migrated meanwhile
    finally:
        held.release()
    thread.join(120)
    assert not thread.is_alive() and errors == []
    assert _revision(fresh_url) == head_revision()
    upgrade_once(fresh_url, on_wait=lambda: (_ for _ in ()).throw(AssertionError("nobody holds it now")))
    assert _revision(fresh_url) == head_revision()
