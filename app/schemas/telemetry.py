"""Telemetry request and response documents. The request models only document the body in
OpenAPI: the endpoints parse raw bytes with ``app.services.telemetry_body``."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.identifiers import ID_PATTERN, MAX_BATCH_ID_LENGTH
from app.schemas.prognosis import Prognosis


class TelemetryIn(BaseModel):
    """A columnar batch for one valve."""

    model_config = ConfigDict(extra="forbid")

    t: list[float] = Field(description="sample times, s (e.g. Unix time); strictly increasing and "
                                       "after the valve's last accepted sample; 1..100000 samples")
    command_ma: list[float] = Field(description="positioner command, mA, within 3.6..21 (NAMUR NE 43)")
    position_deg: list[float] = Field(description="measured position, deg, within -20..110")
    batch_id: str | None = Field(None, max_length=MAX_BATCH_ID_LENGTH,
                                 description="idempotency key: a repeated batch_id is counted once")


class FleetBatchIn(TelemetryIn):
    valve_id: str = Field(pattern=ID_PATTERN)


class FleetTelemetryIn(BaseModel):
    batches: list[FleetBatchIn]


class TelemetryOut(BaseModel):
    accepted: int = Field(description="samples accepted (0 when the batch_id was seen before)")
    duplicate: bool
    prognosis: Prognosis | None


class FleetResult(BaseModel):
    valve_id: str
    batch_id: str | None
    accepted: int
    duplicate: bool
    prognosis: Prognosis | None


class FleetTelemetryOut(BaseModel):
    accepted: int = Field(description="samples accepted over all batches")
    duplicates: int
    results: list[FleetResult]
