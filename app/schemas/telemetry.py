"""Telemetry request and response documents. The request models only document the body in
OpenAPI: the endpoints parse raw bytes with ``app.services.telemetry_body``."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.identifiers import ID_PATTERN, MAX_BATCH_ID_LENGTH, TEXT_PATTERN
from app.schemas.prognosis import Prognosis
from app.settings import Settings

_DEFAULTS = Settings.model_fields
MAX_SAMPLES = _DEFAULTS["max_batch_samples"].default
MAX_BATCHES = _DEFAULTS["max_request_batches"].default
CommandMa = Annotated[float, Field(ge=_DEFAULTS["command_ma_min"].default, le=_DEFAULTS["command_ma_max"].default)]
PositionDeg = Annotated[float, Field(ge=_DEFAULTS["position_deg_min"].default,
                                     le=_DEFAULTS["position_deg_max"].default)]


class TelemetryIn(BaseModel):
    """A columnar batch for one valve: ``t``, ``command_ma`` and ``position_deg`` of equal
    length (else 422). Bounds are the default settings'."""

    model_config = ConfigDict(extra="forbid")

    t: list[float] = Field(min_length=1, max_length=MAX_SAMPLES, description=(
        "sample times, s (e.g. Unix time): strictly increasing (else 422), after the valve's last "
        "accepted sample (else 409) and at most VALVE_HEALTH_FUTURE_TOLERANCE_S (3600 s) ahead of "
        "the server's clock (else 422); more samples than VALVE_HEALTH_MAX_BATCH_SAMPLES: 413"))
    command_ma: list[CommandMa] = Field(min_length=1, max_length=MAX_SAMPLES,
                                        description="positioner command, mA: 0-24 accepted; below 3.6 or above 21 (NAMUR NE 43 loop fault) stored but kept out of the filter")
    position_deg: list[PositionDeg] = Field(min_length=1, max_length=MAX_SAMPLES,
                                            description="measured position, deg")
    batch_id: str | None = Field(None, min_length=1, max_length=MAX_BATCH_ID_LENGTH, pattern=TEXT_PATTERN,
                                 description="idempotency key: a repeated batch_id is counted once")


class FleetBatchIn(TelemetryIn):
    valve_id: str = Field(pattern=ID_PATTERN, description="a registered valve (else 404)")


class FleetTelemetryIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    batches: list[FleetBatchIn] = Field(min_length=1, max_length=MAX_BATCHES, description=(
        "applied in order; at most VALVE_HEALTH_MAX_VALVE_BATCHES_PER_REQUEST (100) of one valve "
        "(else 413)"))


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
