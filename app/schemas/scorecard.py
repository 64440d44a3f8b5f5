"""The scorecard's response: scores of predictions against true ends of life."""

from __future__ import annotations

from pydantic import BaseModel, Field


class Scores(BaseModel):
    lives: int = Field(description="ended lives with a true end of life")
    predictions: int = Field(description="predictions scored (made between 25% and 90% of the true EOL)")
    unbounded: int = Field(description="of those, predictions whose RUL was unbounded")
    in_alpha: float | None = Field(description="share of predictions within +-alpha of the true RUL")
    relative_accuracy: float | None = Field(description="mean of 1 - |true - predicted| / true RUL")
    coverage90: float | None = Field(description="share of p05-p95 intervals containing the true RUL")
    early_miss90: float | None = Field(description="share of predictions whose valve reached end of life before "
                                                   "their p05: the miss a plan built on the interval does not "
                                                   "survive (5% for calibrated intervals)")
    interval_scale_needed90: float | None = Field(
        description="the factor on the p05-p95 half-widths about the p50 that would have made 90% of the "
                    "intervals contain the true RUL: below 1 they were wider than the errors needed, above 1 "
                    "narrower; the model's interval_scale times it about calibrates these lives. null "
                    "without predictions, or where no finite factor would (over 10% unbounded)")
    lives_interval_scale_suggested: float | None = Field(
        description="the tuning.lives_interval_scale for later prognoses: the median over these lives of the "
                    "setting that would have made 95% of each life's intervals contain the true RUL (each "
                    "prediction counted at the lives_interval_scale it was made with); set a model's from its "
                    "entry (docs/api.md, calibrating a model from its ended lives). null without predictions, or "
                    "where the median life needed no finite setting")


class ModelScores(Scores):
    model_id: str
    valves: int


class ValveScores(Scores):
    valve_id: str
    model_id: str


class LifeScores(Scores):
    valve_id: str
    life: int
    model_id: str
    site: str | None
    eol_usage_s: float = Field(description="true end of life in that life's usage time, s")
    eol_source: str | None = Field(description="failed (recorded) or estimate (crossed before replacement)")
    ended_by: str | None


class Scorecard(BaseModel):
    alpha: float
    window: list[float] = Field(description="the share of true EOL between which predictions are scored")
    fleet: Scores
    models: list[ModelScores]
    valves: list[ValveScores]
    lives: list[LifeScores]
