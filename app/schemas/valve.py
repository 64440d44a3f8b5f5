"""Valve registration and fleet listing bodies."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.identifiers import ID_PATTERN, TEXT_PATTERN
from app.schemas.ne107 import Ne107


class ValveIn(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    model_id: str = Field(pattern=ID_PATTERN, description="a registered model (else 422)")
    label: str | None = Field(None, max_length=200, pattern=TEXT_PATTERN)
    site: str | None = Field(None, max_length=100, pattern=TEXT_PATTERN)


class RulSummary(BaseModel):
    mean: float | None
    p05: float | None
    p10: float | None = Field(description="the 10th percentile of the RUL draws")
    p50: float | None
    p95: float | None


class PrognosisSummary(BaseModel):
    model_version: int | None
    status: str | None
    converged: bool | None
    rul_s: RulSummary


class ValveOut(BaseModel):
    valve_id: str
    model_id: str
    label: str | None
    site: str | None
    life: int = Field(description="1 for the first; a replacement or repair starts the next")
    samples: int = Field(description="samples of this life")
    batches: int
    usage_time_s: float = Field(description="usage time of this life, s")
    last_t: float | None
    prognosis: PrognosisSummary | None = Field(description="null until the first batch of this life")
    ne107: Ne107 = Field(description="NAMUR NE 107 status now (stale telemetry judged by the server's clock)")
    received_at: datetime | None = Field(None, description="when the last batch was received (server clock)")
    created_at: datetime
    updated_at: datetime


class ValvePage(BaseModel):
    items: list[ValveOut]
    total: int
    limit: int
    offset: int


class ValveReset(BaseModel):
    valve: ValveOut
    deleted_batches: int
    deleted_snapshots: int


class DueValve(BaseModel):
    valve_id: str
    model_id: str
    label: str | None
    site: str | None
    usage_time_s: float
    last_t: float | None
    rul_at_confidence_s: float | None = Field(
        description="the (1 - confidence) quantile of the RUL, s of usage time")
    due_date: str | None = Field(None, description="when that quantile runs out at the high observed usage "
                                                  "rate, ISO 8601 UTC")
    prognosis: PrognosisSummary


class DuePage(BaseModel):
    horizon_s: float | None
    horizon_days: float | None = None
    confidence: float
    items: list[DueValve]
