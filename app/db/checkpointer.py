"""The SQLite write-ahead-log checkpointer the serving process runs in a background thread."""

from __future__ import annotations

import logging
import threading
from typing import NamedTuple

from sqlalchemy import Engine

from app.db.engine import is_sqlite

log = logging.getLogger("valve_health.db")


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
