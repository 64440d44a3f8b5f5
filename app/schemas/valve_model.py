"""Valve model bodies: the physics parameters (SI units) plus optional filter tuning."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator
from pydantic_core import PydanticCustomError

from app.schemas.ne107 import StatusRulesIn, StatusRulesOut

SURROGATE_STATUS_DOC = "pending, fitting, ready or failed"


# (minimum, maximum, unit and meaning) of every physics parameter a model may have: a decade
# either side of the supported envelope (docs/envelope.md), so any real quarter-turn actuator
# fits and no value can overflow the filter or stall a batch
PHYSICS_BOUNDS: dict[str, tuple[float, float, str]] = {
    "inertia": (5e-4, 1.0, "J, kg m^2"),
    "motor_constant": (5e-3, 3.0, "K, N m/A"),
    "resistance": (0.3, 200.0, "R, nominal motor resistance, ohm"),
    "friction": (0.05, 30.0, "b, nominal friction coefficient, N m s/rad"),
    "supply_voltage": (1.2, 480.0, "Vu, V"),
    "deadband": (0.0, 0.2, "positioner deadband, rad"),
    "min_steady_speed": (2.5e-3, 9.0, "EOL threshold on the steady speed (eq. 19), rad/s; "
                         "between 5% and 100% (exclusive) of the nominal steady speed"),
    "position_noise": (5e-3, 4.0, "position sensor standard deviation, deg"),
    "moving_threshold": (1e-3, 1.0, "|omega| above which the valve counts as moving, rad/s "
                         "(default 0.01); below the nominal steady speed"),
}
# the nominal full-voltage speed Vu K / (K^2 + b R) a model may have, rad/s (envelope 0.1-1.2),
# and the least share of it the end-of-life speed may be (envelope 25-75%: friction may grow 20x)
NOMINAL_SPEED_BOUNDS = (0.01, 12.0)
MIN_EOL_SPEED_SHARE = 0.05

# the same for the filter tuning (prognostics.FilterTuning; rates per second of usage time)
TUNING_BOUNDS: dict[str, tuple[float, float, str]] = {
    "initial_wear_rate": (1e-15, 10.0, "prior median of w_b, s/rad^2 (null: derived from the model)"),
    "initial_wear_rel_std": (0.01, 5.0, "prior std of log w_b"),
    "initial_friction_rel_std": (1e-4, 1.0, "prior std of b over the nominal friction"),
    "initial_speed_std": (1e-6, 10.0, "prior std of omega, rad/s"),
    "process_noise_position": (1e-15, 1e-2, "rad^2/s"),
    "process_noise_speed": (1e-12, 100.0, "(rad/s)^2/s (null: derived from the nominal speed)"),
    "process_noise_friction": (0.0, 1e-2, "relative to b^2, 1/s"),
    "target_spread_initial": (0.01, 2.0, "relative std of w_b controlled to until reached"),
    "target_spread_final": (0.01, 2.0, "relative std of w_b controlled to afterwards; at most "
                            "target_spread_initial"),
    "spread_gain": (1e-4, 10.0, "variance-control gain, 1/s"),
    "initial_wear_noise": (1e-6, 1.0, "initial std rate of log w_b's random walk, 1/sqrt(s)"),
    "gap_s": (0.01, 3600.0, "a longer gap between samples is not usage time, s"),
    "max_substep_s": (0.01, 10.0, "longest piece b is held constant over, s"),
    "sigma_alpha": (0.1, 2.0, "sigma-point spread"),
    "sigma_beta": (0.0, 10.0, "sigma-point prior-knowledge weight"),
    "sigma_kappa": (-3.0, 10.0, "sigma-point secondary scaling"),
    "moving_block_s": (1.0, 86400.0, "block length for the moving-fraction spread, s"),
    "trend_interval_s": (0.1, 3600.0, "usage time between wear-trend samples, s"),
    "trend_warmup_s": (1.0, 1e6, "usage time after convergence before the trend records, s"),
    "trend_min_span": (0.0, 1.0, "friction span (share of new-to-EOL) before the trend is used"),
    "min_wear_rel_std": (1e-4, 1.0, "floor of w_b's relative std used for prediction"),
    "min_friction_rel_std": (1e-5, 1.0, "floor of b's relative std used for prediction"),
    "interval_scale": (0.1, 5.0, "scale of a tracking prognosis's spreads: realized over modelled, "
                       "from the scorecard's coverage"),
    "lives_interval_scale": (0.1, 10.0, "factor on a tracking prognosis's intervals set from the model's "
                             "ended lives (the scorecard's lives_interval_scale_suggested); the valves' own "
                             "calibration does not see it"),
    "rul_cap_s": (1.0, 1e12, "RUL reported for draws that never reach EOL, s"),
}
DERIVED_TUNING = ("initial_wear_rate", "process_noise_speed")


def _bounded(bounds: tuple[float, float, str], *, optional: bool) -> Any:
    lo, hi, doc = bounds
    annotation = float | None if optional else float
    return (annotation, Field(None if optional else ..., ge=lo, le=hi, description=doc))


TuningIn = create_model(
    "TuningIn",
    __config__=ConfigDict(extra="forbid", strict=True),
    __doc__="Filter tuning overrides; a field left out keeps its default (docs/api.md).",
    **{name: (_bounded(b, optional=True) if name in DERIVED_TUNING
              else (float, Field(None, ge=b[0], le=b[1], description=b[2])))
       for name, b in TUNING_BOUNDS.items()},
)

_ValveModelFields = create_model(
    "_ValveModelFields",
    __config__=ConfigDict(extra="forbid", strict=True),
    **{name: _bounded(b, optional=name == "moving_threshold") for name, b in PHYSICS_BOUNDS.items()},
)


class ValveModelIn(_ValveModelFields):  # type: ignore[misc, valid-type]
    """Physics (every bound in docs/api.md) and optional tuning. Besides the bounds of each
    field, the nominal steady speed Vu K / (K^2 + b R) must be within 0.01-12 rad/s and
    ``min_steady_speed`` within 5-100% (exclusive) of it, ``moving_threshold`` below it, and
    ``tuning.target_spread_final`` at most ``tuning.target_spread_initial`` (else 422)."""

    tuning: TuningIn | None = Field(None, description="filter tuning overrides (e.g. gap_s)")  # type: ignore[valid-type]
    ne107: StatusRulesIn | None = Field(None, description=(
        "NAMUR NE 107 rule overrides (e.g. planning_horizon_s); changing only these keeps the version"))

    @model_validator(mode="after")
    def _speeds_inside_the_envelope(self) -> "ValveModelIn":
        nominal = self.supply_voltage * self.motor_constant / (
            self.motor_constant**2 + self.friction * self.resistance)
        lo, hi = NOMINAL_SPEED_BOUNDS
        if not lo <= nominal <= hi:
            raise PydanticCustomError(
                "nominal_speed", "the nominal steady speed Vu K / (K^2 + b R) = {nominal} rad/s is "
                "outside {lo}..{hi} rad/s", {"nominal": f"{nominal:.4g}", "lo": lo, "hi": hi})
        if not self.min_steady_speed >= MIN_EOL_SPEED_SHARE * nominal:
            raise PydanticCustomError(
                "eol_speed_share", "min_steady_speed = {value} rad/s is below {share} of the "
                "nominal steady speed {nominal} rad/s", {"value": self.min_steady_speed,
                                                          "share": f"{MIN_EOL_SPEED_SHARE:.0%}",
                                                          "nominal": f"{nominal:.4g}"})
        return self

    def physics(self) -> dict[str, float]:
        return self.model_dump(exclude={"tuning", "ne107"}, exclude_none=True)

    def tuning_overrides(self) -> dict[str, Any] | None:
        return None if self.tuning is None else self.tuning.model_dump(exclude_unset=True)

    def status_rule_overrides(self) -> dict[str, float] | None:
        return None if self.ne107 is None else (self.ne107.overrides() or None)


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
    ne107: StatusRulesOut = Field(description="the NAMUR NE 107 rules in force (defaults and overrides)")
    surrogate: SurrogateOut | None = Field(description="the surrogate of the current version")
    serving_surrogate_version: int | None = Field(
        description="version whose ready surrogate prognoses use now (the previous one keeps "
                    "serving until the current version's fit is ready); null: direct simulation")
    created_at: datetime
    updated_at: datetime
