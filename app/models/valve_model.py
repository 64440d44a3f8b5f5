"""Valve models (physics parameters + filter tuning, versioned) and their fitted surrogates."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import CheckConstraint, Float, ForeignKey, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import Mapped, mapped_column

from app.db.engine import Base
from app.models.types import BigId, JsonType, UtcDateTime, utcnow

class ValveModel(Base):
    __tablename__ = "valve_models"

    model_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    version: Mapped[int] = mapped_column(Integer, nullable=False)
    params: Mapped[dict[str, Any]] = mapped_column(JsonType, nullable=False)
    tuning: Mapped[dict[str, Any]] = mapped_column(JsonType, nullable=False)
    # NE 107 rule overrides (app.services.ne107.StatusRules fields); None: the defaults
    status_rules: Mapped[dict[str, Any] | None] = mapped_column(JsonType)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
    updated_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)


class Surrogate(Base):
    """The offline eq. 26 fit for one version of a model."""

    __tablename__ = "surrogates"
    __table_args__ = (
        UniqueConstraint("model_id", "model_version"),
        CheckConstraint(
            "status IN ('pending', 'fitting', 'ready', 'failed')", name="status"
        ),
    )

    id: Mapped[int] = mapped_column(BigId, primary_key=True, autoincrement=True)
    model_id: Mapped[str] = mapped_column(
        String(64), ForeignKey("valve_models.model_id", ondelete="CASCADE"), nullable=False
    )
    model_version: Mapped[int] = mapped_column(Integer, nullable=False)
    status: Mapped[str] = mapped_column(String(16), nullable=False, default="pending")
    fit: Mapped[dict[str, Any] | None] = mapped_column(JsonType)  # SurrogateFit.to_dict()
    coefficients: Mapped[list[float] | None] = mapped_column(JsonType)
    domain: Mapped[dict[str, Any] | list[Any] | None] = mapped_column(JsonType)
    max_rel_error: Mapped[float | None] = mapped_column(Float)
    rms_rel_error: Mapped[float | None] = mapped_column(Float)
    message: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
    updated_at: Mapped[datetime] = mapped_column(UtcDateTime, default=utcnow, nullable=False)
