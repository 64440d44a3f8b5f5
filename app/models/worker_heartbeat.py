"""Refit workers' heartbeats: one row per running worker, rewritten every few seconds, read by
the readiness probe (``GET /readyz``) to tell whether any worker is alive."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Index, String
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import UtcDateTime


class WorkerHeartbeat(Base):
    __tablename__ = "worker_heartbeats"
    __table_args__ = (Index("ix_worker_heartbeats_seen_at", "seen_at"),)

    worker_id: Mapped[str] = mapped_column(String(128), primary_key=True)  # host:pid:thread
    started_at: Mapped[datetime] = mapped_column(UtcDateTime, nullable=False)
    seen_at: Mapped[datetime] = mapped_column(UtcDateTime, nullable=False)
