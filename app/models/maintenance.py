"""What the maintenance team did to a valve (``MaintenanceEvent``) and the valve's lives
(``ValveLife``): a replacement or repair starts a new life; a recorded failure, or a
replacement after the estimate crossed end of life, gives the ended life its true end."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Float, ForeignKey, Index, Integer, String
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import BigId, UtcDateTime, utcnow

EVENT_KINDS = ("repaired", "replaced", "inspected", "failed")
# kinds that end the current life and start the next one from the model's nominal state
NEW_LIFE_KINDS = ("repaired", "replaced")


class MaintenanceEvent(Base):
    __tablename__ = "maintenance_events"
    __table_args__ = (Index("ix_maintenance_events_valve_id_t", "valve_id", "t"),)

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), nullable=False
    )
    kind: Mapped[str] = mapped_column(String(16), nullable=False)
    t: Mapped[float] = mapped_column(Float, nullable=False)  # telemetry clock, s
    note: Mapped[str | None] = mapped_column(String(1000))
    life: Mapped[int] = mapped_column(Integer, nullable=False)  # the life it happened in
    usage_time_s: Mapped[float] = mapped_column(Float, nullable=False)  # that life's usage at t
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)


class ValveLife(Base):
    """One life of a valve, from its start (registration or a replacement/repair) to the event
    that ended it; ``eol_usage_s`` is the true end of life in that life's usage time, when known."""

    __tablename__ = "valve_lives"

    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), primary_key=True
    )
    life: Mapped[int] = mapped_column(Integer, primary_key=True)
    model_id: Mapped[str] = mapped_column(String(64), nullable=False)
    started_t: Mapped[float | None] = mapped_column(Float)
    ended_t: Mapped[float | None] = mapped_column(Float)
    ended_by: Mapped[str | None] = mapped_column(String(16))
    usage_time_s: Mapped[float | None] = mapped_column(Float)  # at its end
    eol_usage_s: Mapped[float | None] = mapped_column(Float)
    # where the filter started when not from the model's nominal state (a repair short of new)
    start_friction: Mapped[float | None] = mapped_column(Float)
    start_wear_rate: Mapped[float | None] = mapped_column(Float)
    # how the true EOL is known: "failed" (recorded) or "estimate" (crossed before a replacement)
    eol_source: Mapped[str | None] = mapped_column(String(16))
