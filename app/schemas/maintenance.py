"""Maintenance event bodies, the event and life views."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

EventKind = Literal["repaired", "replaced", "inspected", "failed"]


class EventIn(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)  # t: false is not a time

    kind: EventKind = Field(description="replaced and repaired start the valve's next life; failed records "
                                        "its true end of life")
    t: float = Field(description="when it was done, on the telemetry clock (s, e.g. Unix time)")
    note: str | None = Field(None, max_length=1000)

    @field_validator("t")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError(f"t must be a finite number, was {value!r}")
        return value


class EventOut(BaseModel):
    id: int
    valve_id: str
    kind: EventKind
    t: float
    note: str | None
    life: int = Field(description="the life it happened in")
    usage_time_s: float = Field(description="that life's usage time at t, s")
    starts_life: int | None = Field(description="the life it started (replaced, repaired), else null")
    created_at: datetime


class LifeOut(BaseModel):
    life: int
    model_id: str
    started_t: float | None = Field(description="the event that started it; null for the first life")
    ended_t: float | None
    ended_by: str | None
    usage_time_s: float | None = Field(description="usage time at its end, s")
    eol_usage_s: float | None = Field(description="true end of life in this life's usage time, s, when known")
    eol_source: Literal["failed", "estimate"] | None = Field(
        description="failed: a recorded failure; estimate: the estimate had crossed end of life before the "
                    "replacement or repair")


class EventPage(BaseModel):
    valve_id: str
    life: int = Field(description="the valve's current life")
    items: list[EventOut]
    lives: list[LifeOut]
