"""A registered valve: its model, its persisted filter estimate and its latest prognosis summary
(denormalized into columns so the fleet can be sorted and filtered in SQL)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import BigInteger, Boolean, Float, ForeignKey, Index, Integer, String, false
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import JsonType, UtcDateTime, utcnow


class Valve(Base):
    __tablename__ = "valves"
    __table_args__ = (
        # fleet pages order by RUL, then id: indexes ending in the id serve them without a sort
        Index("ix_valves_site_rul_p50_s_valve_id", "site", "rul_p50_s", "valve_id"),
        Index("ix_valves_rul_p50_s_valve_id", "rul_p50_s", "valve_id"),
        Index("ix_valves_rul_p10_s_valve_id", "rul_p10_s", "valve_id"),
        Index("ix_valves_ne107_rank_valve_id", "ne107_rank", "valve_id"),
        Index("ix_valves_ne107_stale_at", "ne107_stale_at"),
    )

    valve_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    model_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valve_models.model_id", ondelete="RESTRICT"), nullable=False, index=True
    )
    label: Mapped[str | None] = mapped_column(String(200))
    site: Mapped[str | None] = mapped_column(String(100))

    # 1 for the first; a replacement or repair starts the next (app/models/maintenance.py)
    life: Mapped[int] = mapped_column(Integer, nullable=False, server_default="1")
    # ValveEstimate.to_dict() of this life; None until its first batch
    estimate: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    samples: Mapped[int] = mapped_column(BigInteger, nullable=False, default=0)
    batches: Mapped[int] = mapped_column(Integer, nullable=False, default=0)
    usage_time_s: Mapped[float] = mapped_column(Float, nullable=False, default=0.0)
    last_t: Mapped[float | None] = mapped_column(Float)

    # the latest prognosis (app.schemas.prognosis.prognosis_document + valve_id, model_version) and its summary
    prognosis: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    model_version: Mapped[int | None] = mapped_column(Integer)
    rul_mean_s: Mapped[float | None] = mapped_column(Float)
    rul_p05_s: Mapped[float | None] = mapped_column(Float)
    # p10 is exact, from the RUL draws (see services/prognosis_summary.py); default due rule
    rul_p10_s: Mapped[float | None] = mapped_column(Float)
    rul_p50_s: Mapped[float | None] = mapped_column(Float)
    rul_p95_s: Mapped[float | None] = mapped_column(Float)
    status: Mapped[str | None] = mapped_column(String(32))
    # this life's daily usage-rate statistics (app.services.usage_rate.UsageRate.to_dict()) and the
    # high rate (usage s per calendar s) the calendar due rule divides by
    usage_rate: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    usage_rate_high: Mapped[float | None] = mapped_column(Float)
    converged: Mapped[bool | None] = mapped_column(Boolean)

    # NAMUR NE 107 (app/services/ne107.py): the status classified when the last batch arrived,
    # its category's rank (0 failure .. 4 good), that batch's receive time (server clock) and
    # when the telemetry turns stale without another, and the travel deviation under way
    ne107: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    ne107_rank: Mapped[int | None] = mapped_column(Integer)
    received_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    ne107_stale_at: Mapped[datetime | None] = mapped_column(UtcDateTime)
    travel: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    # the NE 107 conditions with an active alarm (app/services/alarms.py), and whether the stale
    # telemetry alarm is raised (what the worker's scan looks for)
    alarm_conditions: Mapped[list[str] | None] = mapped_column(JsonType)
    stale_alarmed: Mapped[bool] = mapped_column(Boolean, nullable=False, server_default=false())

    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
    updated_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
