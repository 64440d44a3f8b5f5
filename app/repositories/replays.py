"""Re-estimation jobs. Claims use ``FOR UPDATE SKIP LOCKED`` on PostgreSQL, as the refit queue
does; a checkpoint or swap goes through only while the job is still held by its worker."""

from __future__ import annotations

from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import and_, bindparam, func, or_, select, update
from sqlalchemy.orm import Session

from app.db.driver_statement import driver_statement
from app.models import ValveReplay
from app.models.replay import ACTIVE_STATES
from app.models.types import utcnow


def add(session: Session, **values: Any) -> ValveReplay:
    row = ValveReplay(status="queued", batches_done=0, samples_done=0, attempts=0, created_at=utcnow(), **values)
    session.add(row)
    session.flush()
    return row


def get(session: Session, replay_id: int) -> ValveReplay | None:
    return session.get(ValveReplay, replay_id)


def active(session: Session, valve_id: str) -> ValveReplay | None:
    """The valve's queued or running replay (at most one), if any."""
    return session.scalars(select(ValveReplay).where(ValveReplay.valve_id == valve_id,
                                                     ValveReplay.status.in_(ACTIVE_STATES))
                           .order_by(ValveReplay.id.desc()).limit(1)).one_or_none()


def latest(session: Session, valve_id: str, *, life: int | None = None) -> ValveReplay | None:
    stmt = select(ValveReplay).where(ValveReplay.valve_id == valve_id)
    if life is not None:
        stmt = stmt.where(ValveReplay.life == life)
    return session.scalars(stmt.order_by(ValveReplay.id.desc()).limit(1)).one_or_none()


# what a replay's status shows (app/services/replay.py ``replay_view``): every column but the
# state it carries (estimate, usage rate, travel, prognosis) and its worker's claim
STATUS_COLUMNS = ("id", "valve_id", "life", "status", "model_id", "model_version", "reason", "batches_done",
                  "batches_total", "samples_done", "attempts", "message", "created_at", "started_at", "finished_at")


def latest_status(session: Session, valve_id: str, *, life: int) -> Any | None:
    """The ``STATUS_COLUMNS`` of the life's latest replay, None if it was never replayed: on the
    driver's cursor, without the stored state (every GET of a prognosis asks)."""

    def build():
        r = ValveReplay.__table__.c
        latest = (select(func.max(r.id)).where(r.valve_id == bindparam("valve_id"), r.life == bindparam("life"))
                  .scalar_subquery())
        return select(*(r[c] for c in STATUS_COLUMNS)).where(r.valve_id == bindparam("valve_id"), r.id == latest)

    rows = driver_statement(session, "replays.latest_status", build).fetch_all(
        session, {"valve_id": valve_id, "life": life})
    return rows[0] if rows else None


def claim_next(session: Session, *, worker_id: str, lease_s: float, valve_id: str | None = None,
               now: datetime | None = None) -> ValveReplay | None:
    """Mark the oldest claimable replay (of ``valve_id`` if given) running for ``worker_id``:
    a queued one, or a running one whose worker has not checkpointed for ``lease_s`` (it died)."""
    now = now or utcnow()
    stale = now - timedelta(seconds=lease_s)
    stmt = (select(ValveReplay)
            .where(or_(ValveReplay.status == "queued",
                       and_(ValveReplay.status == "running", ValveReplay.claimed_at < stale)))
            .order_by(ValveReplay.id).limit(1).with_for_update(skip_locked=True))
    if valve_id is not None:
        stmt = stmt.where(ValveReplay.valve_id == valve_id)
    row = session.scalars(stmt).one_or_none()
    if row is None:
        return None
    row.status, row.claimed_by, row.claimed_at = "running", worker_id, now
    row.started_at = row.started_at or now
    row.attempts += 1
    session.flush()
    return row


def held(session: Session, replay_id: int, *, worker_id: str) -> ValveReplay | None:
    """The replay, row-locked, while ``worker_id`` still holds it (None once it was superseded
    or claimed by another worker after its lease ran out)."""
    return session.scalars(select(ValveReplay).where(
        ValveReplay.id == replay_id, ValveReplay.status == "running",
        ValveReplay.claimed_by == worker_id).with_for_update()
        .execution_options(populate_existing=True)).one_or_none()


def finish(row: ValveReplay, *, status: str, message: str | None = None) -> None:
    row.status, row.message, row.finished_at = status, message, utcnow()
    row.estimate = row.usage_rate = row.travel = row.prognosis = None  # the checkpoint is of no use any more


def supersede_active(session: Session, valve_ids: list[str], *, message: str) -> None:
    if valve_ids:
        session.execute(update(ValveReplay)
                        .where(ValveReplay.valve_id.in_(valve_ids), ValveReplay.status.in_(ACTIVE_STATES))
                        .values(status="superseded", message=message, finished_at=utcnow(),
                                estimate=None, usage_rate=None, travel=None, prognosis=None))


def replayed_until(session: Session, valve_id: str) -> float | None:
    """How far the valve's active replay has read its stored batches: retention may drop only
    batches ending at or before it (``-inf`` before the replay's first checkpoint; None: no
    active replay)."""
    rows = session.execute(select(ValveReplay.through_t).where(
        ValveReplay.valve_id == valve_id, ValveReplay.status.in_(ACTIVE_STATES))).all()
    if not rows:
        return None
    return min(float("-inf") if r.through_t is None else r.through_t for r in rows)

