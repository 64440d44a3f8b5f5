"""Responses of the dashboard's read endpoints (app/api/routes/dashboard_data.py)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from app.schemas.ne107 import Ne107
from app.schemas.prognosis import Prognosis


class FleetItem(BaseModel):
    valve_id: str
    model_id: str
    label: str | None
    site: str | None
    life: int
    last_t: float | None
    prognosis: Prognosis | None
    ne107: Ne107


class FleetPrognoses(BaseModel):
    items: list[FleetItem]
    total: int
    limit: int
    offset: int


class RecentSamples(BaseModel):
    valve_id: str
    seconds: float
    t: list[float]
    command_ma: list[float]
    command_deg: list[float]
    position_deg: list[float]


class MinuteSummaries(BaseModel):
    """Columns, one entry per minute that holds samples, oldest first."""

    valve_id: str
    seconds: float
    minute_t: list[float]
    n: list[int]
    position_min_deg: list[float]
    position_max_deg: list[float]
    position_mean_deg: list[float]
    command_changes: list[int]
    moving_s: list[float]
    rolled_up: list[bool]


class SessionInfo(BaseModel):
    auth_required: bool
    role: str | None
    can_read: bool
    can_act: bool = Field(description="the key may acknowledge and silence alarms (admin)")
