"""The NAMUR NE 107 status as the API shows it, and a model's overridable status rules."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Ne107Category = Literal["failure", "check_function", "out_of_specification", "maintenance_required", "good"]
CATEGORY_DOC = ("failure | check_function | out_of_specification | maintenance_required | good "
                "(most severe first; docs/api.md has the rules)")


class Ne107Reason(BaseModel):
    code: str = Field(description="the condition: end_of_life, no_movement, loop_fault, stale_telemetry, "
                                  "learning, no_data, travel_deviation, stroke_time_warning, eol_within_horizon")
    category: Ne107Category
    message: str


class Ne107(BaseModel):
    category: Ne107Category = Field(description=CATEGORY_DOC)
    reasons: list[Ne107Reason] = Field(description="every condition that holds, most severe first; empty when good")


class StatusRulesIn(BaseModel):
    """Overrides of the NE 107 rules of a model; a field left out keeps its default."""

    model_config = ConfigDict(extra="forbid", strict=True)

    planning_horizon_s: float | None = Field(None, gt=0, le=1e12, description=(
        "usage time ahead maintenance is planned for, s (default 604800: 7 days of usage)"))
    confidence: float | None = Field(None, ge=0.05, le=0.95, description=(
        "maintenance_required once P(EOL within the horizon) reaches this (default 0.9)"))
    stroke_time_warning_fraction: float | None = Field(None, gt=0, lt=1, description=(
        "out_of_specification above this share of the stroke-time limit (default 0.8)"))
    travel_deviation_deg: float | None = Field(None, gt=0, le=90, description=(
        "a position this far from the set-point deviates, deg (default 5; at least the deadband)"))
    travel_deviation_s: float | None = Field(None, gt=0, le=86400, description=(
        "out_of_specification when a deviation lasts longer, s of telemetry (default 120)"))
    no_movement_s: float | None = Field(None, gt=0, le=86400, description=(
        "failure when a deviation lasts this long, s of telemetry (default 60) ..."))
    no_movement_deg: float | None = Field(None, gt=0, le=90, description=(
        "... while the valve moves less than this, deg (default 1)"))
    stale_after_s: float | None = Field(None, gt=0, le=1e8, description=(
        "check_function when no batch was received for this long, s of the server's clock (default 900)"))

    def overrides(self) -> dict[str, float]:
        return {k: v for k, v in self.model_dump(exclude_unset=True).items() if v is not None}


class StatusRulesOut(BaseModel):
    planning_horizon_s: float
    confidence: float
    stroke_time_warning_fraction: float
    travel_deviation_deg: float
    travel_deviation_s: float
    no_movement_s: float
    no_movement_deg: float
    stale_after_s: float
