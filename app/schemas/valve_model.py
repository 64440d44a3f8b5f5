"""Valve model bodies: the physics parameters (SI units) plus optional filter tuning."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

SURROGATE_STATUS_DOC = "pending, fitting, ready or failed"


class ValveModelIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    inertia: float = Field(description="J, kg m^2")
    motor_constant: float = Field(description="K, N m/A")
    resistance: float = Field(description="R, nominal motor resistance, ohm")
    friction: float = Field(description="b, nominal friction coefficient, N m s/rad")
    supply_voltage: float = Field(description="Vu, V")
    deadband: float = Field(description="positioner deadband, rad")
    min_steady_speed: float = Field(description="EOL threshold on the steady speed (eq. 19), rad/s")
    position_noise: float = Field(description="position sensor standard deviation, deg")
    moving_threshold: float | None = Field(
        None, description="|omega| above which the valve counts as moving, rad/s (default 0.01)")
    tuning: dict[str, Any] | None = Field(
        None, description="filter tuning overrides (FilterTuning fields, e.g. gap_s)")

    def physics(self) -> dict[str, float]:
        return self.model_dump(exclude={"tuning"}, exclude_none=True)


class SurrogateOut(BaseModel):
    model_config = ConfigDict(extra="allow")

    model_version: int
    status: str = Field(description=SURROGATE_STATUS_DOC)
    coefficients: list[float] | None = None
    domain: Any = None
    max_rel_error: float | None = None
    rms_rel_error: float | None = None
    message: str | None = None
    updated_at: datetime | None = None


class ValveModelOut(BaseModel):
    model_id: str
    version: int
    inertia: float
    motor_constant: float
    resistance: float
    friction: float
    supply_voltage: float
    deadband: float
    min_steady_speed: float
    position_noise: float
    moving_threshold: float
    tuning: dict[str, Any]
    surrogate: SurrogateOut | None = Field(description="the surrogate of the current version")
    serving_surrogate_version: int | None = Field(
        description="version whose ready surrogate prognoses use now (the previous one keeps "
                    "serving until the current version's fit is ready); null: direct simulation")
    created_at: datetime
    updated_at: datetime
