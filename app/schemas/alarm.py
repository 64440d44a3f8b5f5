"""Alarm bodies: the alarm as listed, its history, and the acknowledge and silence requests."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field, model_validator

from app.schemas.identifiers import TEXT_PATTERN
from app.schemas.ne107 import Ne107Category

Note = str | None
NOTE_FIELD = Field(None, max_length=500, pattern=TEXT_PATTERN, description="free text, at most 500 characters")


class AlarmOut(BaseModel):
    id: int
    valve_id: str
    site: str | None
    life: int = Field(description="the valve's life it was raised in")
    condition: str = Field(description="the NE 107 reason code it was raised for (docs/api.md)")
    severity: Ne107Category = Field(description="the NE 107 category of its condition")
    message: str
    state: Literal["active", "cleared"] = Field(description="active while its condition holds")
    acknowledged: bool
    acknowledged_by: str | None = Field(description="the name of the API key that acknowledged it")
    acknowledged_at: datetime | None
    ack_note: str | None
    silenced_until: datetime | None
    silenced: bool = Field(description="silenced_until is later than now")
    raised_at: datetime
    cleared_at: datetime | None
    updated_at: datetime


class AlarmTransitionOut(BaseModel):
    id: int
    kind: Literal["raised", "acknowledged", "silenced", "cleared"]
    at: datetime
    by: str | None = Field(description="the name of the API key, or \"system\" for raised and cleared")
    note: str | None
    silenced_until: datetime | None


class AlarmDetail(AlarmOut):
    history: list[AlarmTransitionOut] = Field(description="every transition, oldest first")


class AlarmPage(BaseModel):
    items: list[AlarmOut]
    total: int
    limit: int
    offset: int


class AckIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    note: Note = NOTE_FIELD


class SilenceIn(BaseModel):
    """Exactly one of ``until`` and ``for_s``."""

    model_config = ConfigDict(extra="forbid")

    until: AwareDatetime | None = Field(None, description="ISO 8601 with an offset, e.g. 2026-12-17T06:00:00Z")
    for_s: float | None = Field(None, gt=0, le=366 * 86400, description="silence for this many seconds from now")
    note: Note = NOTE_FIELD

    @model_validator(mode="after")
    def _one_of(self) -> "SilenceIn":
        if (self.until is None) == (self.for_s is None):
            raise ValueError("give exactly one of until (a time) and for_s (seconds from now)")
        return self
