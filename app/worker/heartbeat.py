"""A refit worker's heartbeat: a thread that rewrites the worker's row every few seconds while
the worker runs (also during a long fit), and removes it when the worker stops."""

from __future__ import annotations

import logging
import threading

from app.db.engine import Database
from app.models.types import utcnow
from app.repositories import worker_heartbeats as heartbeats_repo

log = logging.getLogger("valve_health.worker")


class Heartbeat:
    def __init__(self, db: Database, worker_id: str, every_s: float) -> None:
        self._db, self._worker_id, self._every_s = db, worker_id, every_s
        self._started_at = utcnow()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="worker-heartbeat", daemon=True)

    def beat(self) -> bool:
        try:
            with self._db.write() as session:
                heartbeats_repo.beat(session, self._worker_id, now=utcnow(), started_at=self._started_at)
            return True
        except Exception as exc:  # the database is away: readiness says so; the next beat may get through
            log.warning("worker heartbeat failed: %s", type(exc).__name__)
            return False

    def _run(self) -> None:
        while not self._stop.wait(self._every_s):
            self.beat()

    def __enter__(self) -> "Heartbeat":
        self.beat()
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join()
        try:
            with self._db.write() as session:
                heartbeats_repo.forget(session, self._worker_id)
        except Exception as exc:
            log.warning("worker heartbeat row not removed: %s", type(exc).__name__)
