"""The fleet-wide figures ``GET /metrics`` reads from the database at scrape time: valves by
status, the oldest latest-prognosis, refit jobs by status and the durations of finished ones."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import RefitJob, Valve

NO_PROGNOSIS = "none"  # the status label of valves that have no prognosis yet
RECENT_JOBS = 1000  # refit durations are taken over the newest finished jobs


def valves_by_status(session: Session) -> dict[str, int]:
    rows = session.execute(select(Valve.status, func.count()).group_by(Valve.status))
    return {status or NO_PROGNOSIS: count for status, count in rows}


def oldest_prognosis_at(session: Session) -> datetime | None:
    return session.scalar(select(func.min(Valve.updated_at)).where(Valve.status.is_not(None)))


def jobs_by_status(session: Session) -> dict[str, int]:
    return dict(session.execute(select(RefitJob.status, func.count()).group_by(RefitJob.status)).all())


def recent_refit_durations_s(session: Session) -> list[float]:
    rows = session.execute(
        select(RefitJob.claimed_at, RefitJob.finished_at)
        .where(RefitJob.status.in_(("done", "failed")), RefitJob.claimed_at.is_not(None),
               RefitJob.finished_at.is_not(None))
        .order_by(RefitJob.id.desc()).limit(RECENT_JOBS))
    return [max(0.0, (finished - claimed).total_seconds()) for claimed, finished in rows]
