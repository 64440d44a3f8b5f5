"""Alarms: one per valve and NE 107 condition while it holds (``Alarm``), with the history of
every transition it went through (``AlarmTransition``: raised, acknowledged, silenced, cleared)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import Boolean, CheckConstraint, ForeignKey, Index, Integer, String, text
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import BigId, JsonType, UtcDateTime, utcnow

ALARM_STATES = ("active", "cleared")
TRANSITION_KINDS = ("raised", "acknowledged", "silenced", "cleared")
ACTIVE = text("state = 'active'")


class Alarm(Base):
    __tablename__ = "alarms"
    __table_args__ = (
        # raised once per condition: at most one active alarm per valve and condition
        Index("uq_alarms_valve_id_condition_active", "valve_id", "condition", unique=True,
              sqlite_where=ACTIVE, postgresql_where=ACTIVE),
        Index("ix_alarms_state_severity_rank_id", "state", "severity_rank", "id"),
        Index("ix_alarms_valve_id_id", "valve_id", "id"),
        CheckConstraint("state IN ('active', 'cleared')", name="state"),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    valve_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valves.valve_id", ondelete="CASCADE"), nullable=False)
    life: Mapped[int] = mapped_column(Integer, nullable=False)
    condition: Mapped[str] = mapped_column(String(32), nullable=False)  # an NE 107 reason code
    severity: Mapped[str] = mapped_column(String(32), nullable=False)  # its NE 107 category
    severity_rank: Mapped[int] = mapped_column(Integer, nullable=False)  # 0 failure .. 3 maintenance_required
    message: Mapped[str] = mapped_column(String(500), nullable=False)
    state: Mapped[str] = mapped_column(String(16), nullable=False)
    acknowledged: Mapped[bool] = mapped_column(Boolean, nullable=False, default=False)
    acknowledged_by: Mapped[str | None] = mapped_column(String(100))
    acknowledged_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    ack_note: Mapped[str | None] = mapped_column(String(500))
    silenced_until: Mapped[datetime | None] = mapped_column(UtcDateTime)
    raised_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
    cleared_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    updated_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)


class AlarmTransition(Base):
    """One step of an alarm's history; ``alarm`` is the alarm as it stood after it (the API
    view), so the history is complete on its own and the live stream can send it as is."""

    __tablename__ = "alarm_transitions"
    __table_args__ = (
        Index("ix_alarm_transitions_alarm_id_id", "alarm_id", "id"),
        CheckConstraint("kind IN ('raised', 'acknowledged', 'silenced', 'cleared')", name="kind"),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    alarm_id: Mapped[int] = mapped_column(
        BigId, ForeignKey("alarms.id", ondelete="CASCADE"), nullable=False)
    kind: Mapped[str] = mapped_column(String(16), nullable=False)
    at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
    by: Mapped[str | None] = mapped_column(String(100))  # the name of the API key, or "system"
    note: Mapped[str | None] = mapped_column(String(500))
    silenced_until: Mapped[datetime | None] = mapped_column(UtcDateTime)
    alarm: Mapped[dict[str, Any]] = mapped_column(JsonType, nullable=False)
