"""What the database holds, read directly (the service has no use for these queries)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import RefitJob, TelemetryBatch


def jobs_of(session: Session, model_id: str) -> list[RefitJob]:
    return list(session.scalars(select(RefitJob).where(RefitJob.model_id == model_id).order_by(RefitJob.id)))


def batches_of(session: Session, valve_id: str) -> list[TelemetryBatch]:
    return list(session.scalars(
        select(TelemetryBatch).where(TelemetryBatch.valve_id == valve_id).order_by(TelemetryBatch.t0)))
