"""Re-estimation jobs (``ValveReplay``): one valve's current life replayed from its stored raw
telemetry under a new model version, checkpointed chunk by chunk so a crash resumes it."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import BigInteger, CheckConstraint, Float, ForeignKey, Index, Integer, String, Text
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import BigId, JsonType, UtcDateTime, utcnow

REPLAY_STATES = ("queued", "running", "done", "refused", "superseded", "failed")
ACTIVE_STATES = ("queued", "running")


class ValveReplay(Base):
    __tablename__ = "valve_replays"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'done', 'refused', 'superseded', 'failed')",
                        name="status"),
        Index("ix_valve_replays_valve_id_id", "valve_id", "id"),
        Index("ix_valve_replays_status_id", "status", "id"),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), nullable=False
    )
    model_id: Mapped[str] = mapped_column(String(64), nullable=False)
    model_version: Mapped[int] = mapped_column(Integer, nullable=False)  # replayed under this version
    life: Mapped[int] = mapped_column(Integer, nullable=False)  # the valve's life it re-estimates
    reason: Mapped[str] = mapped_column(String(16), nullable=False)  # model_change | request
    status: Mapped[str] = mapped_column(String(16), nullable=False, default="queued")
    # checkpoint: the stored batches replayed so far end at through_t; estimate, usage_rate and
    # travel are the partial ValveEstimate, UsageRate and NE 107 TravelState after them, prognosis
    # the prognosis document after the last of them that reached the filter
    through_t: Mapped[float | None] = mapped_column(Float)
    batches_done: Mapped[int] = mapped_column(Integer, nullable=False, default=0)
    batches_total: Mapped[int | None] = mapped_column(Integer)  # the life's stored batches when last counted
    samples_done: Mapped[int] = mapped_column(BigInteger, nullable=False, default=0)
    estimate: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    usage_rate: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    travel: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    prognosis: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    attempts: Mapped[int] = mapped_column(Integer, nullable=False, default=0)
    claimed_by: Mapped[str | None] = mapped_column(String(128))
    claimed_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    message: Mapped[str | None] = mapped_column(Text)  # why it was refused, superseded or failed
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
    started_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
