"""Refit workers' heartbeat rows: written by each worker, read by the readiness probe."""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session

from app.models import WorkerHeartbeat

# a row not rewritten for this long belongs to a worker that died without saying goodbye
FORGET_AFTER = timedelta(days=1)


def beat(session: Session, worker_id: str, *, now: datetime, started_at: datetime) -> None:
    """Record that ``worker_id`` is alive at ``now``; forget workers silent for a day."""
    done = session.execute(update(WorkerHeartbeat).where(WorkerHeartbeat.worker_id == worker_id)
                           .values(seen_at=now)).rowcount
    if not done:
        session.add(WorkerHeartbeat(worker_id=worker_id, started_at=started_at, seen_at=now))
    session.execute(delete(WorkerHeartbeat).where(WorkerHeartbeat.seen_at < now - FORGET_AFTER))


def forget(session: Session, worker_id: str) -> None:
    session.execute(delete(WorkerHeartbeat).where(WorkerHeartbeat.worker_id == worker_id))


def last_seen(session: Session) -> datetime | None:
    """When the most recently seen worker last wrote its heartbeat (None: no worker ever)."""
    return session.scalar(select(func.max(WorkerHeartbeat.seen_at)))
