"""A valve's re-estimation job (``POST/GET /valves/{id}/replay``)."""

from __future__ import annotations

from datetime import datetime

from pydantic import Field

from app.schemas.prognosis import ReplayStatus


class ReplayOut(ReplayStatus):
    valve_id: str
    life: int = Field(description="the valve's life it re-estimates, from the life's start")
    model_id: str
    samples_done: int = Field(description="samples replayed so far")
    attempts: int = Field(description="workers that claimed it (more than one: it resumed after a crash)")
    started_at: datetime | None
