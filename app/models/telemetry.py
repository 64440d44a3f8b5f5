"""Accepted telemetry batches (samples packed as float64 bytes), the per-minute rollups kept
when raw batches are pruned, and prognosis snapshots."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import BigInteger, Float, ForeignKey, Index, Integer, LargeBinary, String, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import BigId, JsonType, UtcDateTime, utcnow


class TelemetryBatch(Base):
    """One accepted batch; ``t_s``, ``command_ma``, ``position_deg`` are little-endian float64."""

    __tablename__ = "telemetry_batches"
    __table_args__ = (
        UniqueConstraint("valve_id", "batch_id"),
        Index("ix_telemetry_batches_valve_id_t0", "valve_id", "t0"),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), nullable=False
    )
    batch_id: Mapped[str | None] = mapped_column(String(128))
    t0: Mapped[float] = mapped_column(Float, nullable=False)
    t1: Mapped[float] = mapped_column(Float, nullable=False)
    n: Mapped[int] = mapped_column(Integer, nullable=False)
    t_s: Mapped[bytes] = mapped_column(LargeBinary, nullable=False)
    command_ma: Mapped[bytes] = mapped_column(LargeBinary, nullable=False)
    position_deg: Mapped[bytes] = mapped_column(LargeBinary, nullable=False)
    model_version: Mapped[int] = mapped_column(Integer, nullable=False)
    received_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)


class TelemetryRollup(Base):
    """One minute of a valve's telemetry whose raw batches were pruned
    (``prognostics.minute_rollup``); ``minute_t`` is the minute's start on the telemetry clock."""

    __tablename__ = "telemetry_rollups"
    __table_args__ = (UniqueConstraint("valve_id", "minute_t"),)

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), nullable=False
    )
    minute_t: Mapped[float] = mapped_column(Float, nullable=False)
    n: Mapped[int] = mapped_column(Integer, nullable=False)
    position_min_deg: Mapped[float] = mapped_column(Float, nullable=False)
    position_max_deg: Mapped[float] = mapped_column(Float, nullable=False)
    position_mean_deg: Mapped[float] = mapped_column(Float, nullable=False)
    command_changes: Mapped[int] = mapped_column(Integer, nullable=False)
    moving_s: Mapped[float] = mapped_column(Float, nullable=False)
    # the model version whose deadband and gap defined moving_s
    model_version: Mapped[int] = mapped_column(Integer, nullable=False)


class PrognosisSnapshot(Base):
    """The prognosis after one accepted batch, for history plots."""

    __tablename__ = "prognosis_snapshots"
    __table_args__ = (Index("ix_prognosis_snapshots_valve_id_last_t", "valve_id", "last_t"),)

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), nullable=False
    )
    last_t: Mapped[float] = mapped_column(Float, nullable=False)
    usage_time_s: Mapped[float] = mapped_column(Float, nullable=False)
    samples: Mapped[int] = mapped_column(BigInteger, nullable=False)
    model_version: Mapped[int] = mapped_column(Integer, nullable=False)
    life: Mapped[int] = mapped_column(Integer, nullable=False, server_default="1")
    rul_p50_s: Mapped[float | None] = mapped_column(Float)
    prognosis: Mapped[dict[str, Any]] = mapped_column(JsonType, nullable=False)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
