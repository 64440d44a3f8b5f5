"""SQLite write-ahead-log checkpoints moved out of the request path (WalCheckpointer)."""

from __future__ import annotations

import shutil
import sqlite3
import time
from pathlib import Path

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from app.db.checkpointer import WalCheckpointer

from app.db.engine import make_engine

PAGE_BLOB = b"\x5a" * 4000  # about one 4 KiB page per row


def _fill(engine: sa.Engine, rows: int) -> None:
    with engine.begin() as conn:
        conn.exec_driver_sql("CREATE TABLE IF NOT EXISTS blobs (id INTEGER PRIMARY KEY, data BLOB)")
    for start in range(0, rows, 100):  # many commits, as a stream of requests makes
        with engine.begin() as conn:
            conn.execute(sa.text("INSERT INTO blobs (data) VALUES (:d)"), [{"d": PAGE_BLOB}] * min(100, rows - start))


def _autocheckpoint(engine: sa.Engine) -> int:
    with engine.connect() as conn:
        return conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar_one()


def _rows_in_main_file(db_file: Path, tmp_path: Path) -> int:
    """Row count of the database file alone, without its -wal: what a checkpoint has copied."""
    copy = tmp_path / "main-only.db"
    shutil.copyfile(db_file, copy)
    with sqlite3.connect(copy) as conn:
        if not conn.execute("SELECT 1 FROM sqlite_master WHERE name = 'blobs'").fetchone():
            return 0  # even the CREATE TABLE is still in the log
        return conn.execute("SELECT count(*) FROM blobs").fetchone()[0]


def test_engine_leaves_checkpoints_to_sqlite_by_default(tmp_path):
    engine = make_engine(f"sqlite:///{tmp_path / 'a.db'}")
    assert _autocheckpoint(engine) == 1000
    engine.dispose()


def test_checkpoint_copies_the_whole_log_into_the_database_file(tmp_path):
    db_file = tmp_path / "b.db"
    engine = make_engine(f"sqlite:///{db_file}", sqlite_autocheckpoint=False)
    assert _autocheckpoint(engine) == 0
    _fill(engine, 1500)
    wal = Path(f"{db_file}-wal")
    assert wal.stat().st_size > 1500 * 4096  # past SQLite's 1,000-page threshold: nobody checkpointed
    assert _rows_in_main_file(db_file, tmp_path) == 0

    result = WalCheckpointer(engine, 1.0).checkpoint()

    assert not result.busy
    assert result.log_frames > 1500
    assert result.checkpointed_frames == result.log_frames
    assert _rows_in_main_file(db_file, tmp_path) == 1500
    engine.dispose()


def test_background_thread_checkpoints_while_writes_go_on(tmp_path):
    db_file = tmp_path / "c.db"
    engine = make_engine(f"sqlite:///{db_file}", sqlite_autocheckpoint=False)
    checkpointer = WalCheckpointer(engine, 0.05)
    checkpointer.start()
    try:
        _fill(engine, 300)
        deadline = time.monotonic() + 10
        while _rows_in_main_file(db_file, tmp_path) < 300:
            assert time.monotonic() < deadline, "no checkpoint reached the database file"
            time.sleep(0.05)
    finally:
        checkpointer.stop()
    assert checkpointer.checkpoints >= 2  # at least one periodic one and the final one
    _fill(engine, 10)  # after stop() nothing checkpoints: the new rows stay in the log
    time.sleep(0.2)
    assert _rows_in_main_file(db_file, tmp_path) == 300
    engine.dispose()


def test_stop_checkpoints_what_is_left(tmp_path):
    db_file = tmp_path / "d.db"
    engine = make_engine(f"sqlite:///{db_file}", sqlite_autocheckpoint=False)
    checkpointer = WalCheckpointer(engine, 3600.0)  # the periodic one never comes
    checkpointer.start()
    _fill(engine, 50)
    checkpointer.stop()
    assert _rows_in_main_file(db_file, tmp_path) == 50
    engine.dispose()


def test_checkpointer_refuses_other_databases():
    engine = make_engine("postgresql://nobody@127.0.0.1:1/none")  # never connected
    with pytest.raises(ValueError, match="SQLite"):
        WalCheckpointer(engine, 1.0)


@pytest.mark.parametrize(("interval_s", "expected"), [(1.0, 0), (0.0, 1000)])
def test_server_turns_commit_checkpoints_off_only_when_it_runs_its_own(tmp_path, interval_s, expected):
    from app.main import create_app
    from app.settings import Settings

    settings = Settings(database_url=f"sqlite:///{tmp_path / 'e.db'}", sqlite_checkpoint_s=interval_s)
    with TestClient(create_app(settings, apply_migrations=True)) as client:
        assert client.get("/healthz").status_code == 200
        assert _autocheckpoint(client.app.state.db.engine) == expected
