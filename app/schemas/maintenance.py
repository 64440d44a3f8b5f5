"""Maintenance event bodies, the event and life views."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.schemas.valve_model import PHYSICS_BOUNDS, TUNING_BOUNDS

EventKind = Literal["repaired", "replaced", "inspected", "failed"]


_FRICTION = PHYSICS_BOUNDS["friction"]
_WEAR_RATE = TUNING_BOUNDS["initial_wear_rate"]


class LifeStart(BaseModel):
    """Where a repaired valve's next life starts when it is not as good as new (each field left
    out keeps the model's nominal value)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    friction: float | None = Field(None, ge=_FRICTION[0], le=_FRICTION[1],
                                   description="friction coefficient b at the start of the life, N m s/rad "
                                               "(default: the model's nominal friction)")
    wear_rate: float | None = Field(None, ge=_WEAR_RATE[0], le=_WEAR_RATE[1],
                                    description="prior median of the wear rate w_b, s/rad^2 (default: the "
                                                "model's prior)")


class EventIn(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)  # t: false is not a time

    kind: EventKind = Field(description="replaced and repaired start the valve's next life; failed records "
                                        "its true end of life")
    t: float = Field(description="when it was done, on the telemetry clock (s, e.g. Unix time)")
    note: str | None = Field(None, max_length=1000)
    start: LifeStart | None = Field(None, description="replaced or repaired only: the next life's starting "
                                                      "friction and wear-rate prior, when not the model's nominal ones")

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
    start_friction: float | None = Field(description="the friction it started from when not the model's "
                                                     "nominal one, N m s/rad")
    start_wear_rate: float | None = Field(description="the wear-rate prior it started from when not the "
                                                      "model's, s/rad^2")
    eol_source: Literal["failed", "estimate"] | None = Field(
        description="failed: a recorded failure; estimate: the estimate had crossed end of life before the "
                    "replacement or repair")


class EventPage(BaseModel):
    valve_id: str
    life: int = Field(description="the valve's current life")
    items: list[EventOut]
    lives: list[LifeOut]
