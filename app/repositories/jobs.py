"""The refit job queue. Claims use ``FOR UPDATE SKIP LOCKED`` on PostgreSQL so any number of
workers can poll; on SQLite the write transaction (BEGIN IMMEDIATE) serializes claimers."""

from __future__ import annotations

from datetime import datetime, timedelta

from sqlalchemy import and_, or_, select, update
from sqlalchemy.orm import Session

from app.models import RefitJob
from app.models.types import utcnow


def enqueue(session: Session, *, model_id: str, model_version: int) -> RefitJob:
    job = RefitJob(model_id=model_id, model_version=model_version, status="queued", attempts=0,
                   created_at=utcnow())
    session.add(job)
    session.flush()
    return job


def supersede_queued(session: Session, model_id: str, *, below_version: int) -> None:
    session.execute(
        update(RefitJob)
        .where(RefitJob.model_id == model_id, RefitJob.model_version < below_version,
               RefitJob.status == "queued")
        .values(status="superseded", finished_at=utcnow())
    )


def claim_next(session: Session, *, worker_id: str, lease_s: float,
               now: datetime | None = None) -> RefitJob | None:
    """Mark the oldest claimable job running for ``worker_id`` and return it (None: queue empty).

    A job left running longer than ``lease_s`` (its worker died) is claimable again.
    """
    now = now or utcnow()
    stale = now - timedelta(seconds=lease_s)
    stmt = (
        select(RefitJob)
        .where(or_(RefitJob.status == "queued",
                   and_(RefitJob.status == "running", RefitJob.claimed_at < stale)))
        .order_by(RefitJob.id)
        .limit(1)
        .with_for_update(skip_locked=True)
    )
    job = session.scalars(stmt).one_or_none()
    if job is None:
        return None
    job.status = "running"
    job.claimed_by = worker_id
    job.claimed_at = now
    job.attempts += 1
    session.flush()
    return job


def get(session: Session, job_id: int) -> RefitJob | None:
    return session.get(RefitJob, job_id)


def _held_by(job_id: int, worker_id: str):
    return and_(RefitJob.id == job_id, RefitJob.status == "running", RefitJob.claimed_by == worker_id)


def renew_lease(session: Session, job_id: int, *, worker_id: str, now: datetime | None = None) -> bool:
    """Move the claim of a job ``worker_id`` still holds to ``now``; False when it holds it no more
    (its lease ran out and another worker claimed the job)."""
    result = session.execute(update(RefitJob).where(_held_by(job_id, worker_id)).values(claimed_at=now or utcnow()))
    return result.rowcount == 1


def finish(session: Session, job_id: int, *, status: str, error: str | None = None,
           worker_id: str | None = None) -> bool:
    """Close a job; with ``worker_id``, only while that worker still holds it (returns False if not)."""
    where = _held_by(job_id, worker_id) if worker_id is not None else RefitJob.id == job_id
    result = session.execute(update(RefitJob).where(where).values(status=status, error=error, finished_at=utcnow()))
    return result.rowcount == 1
