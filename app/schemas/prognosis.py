"""The prognosis as the API returns it: the wire form of the library's ``Prognosis``
(``prognosis_document``) plus valve_id and model_version. Non-finite numbers and RUL figures
that rest on draws which never reach end of life are sent as null, with the reason."""

from __future__ import annotations

import math
from datetime import datetime
from typing import Any

from prognostics import Prognosis as LibraryPrognosis
from prognostics.rul import N_DRAWS, Summary
from pydantic import BaseModel, ConfigDict, Field

from app.schemas.ne107 import Ne107


def _finite(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def _finite_summary(s: Summary) -> dict[str, float | None]:
    return {k: _finite(v) for k, v in s.as_dict().items()}


SUMMARY_LEVELS = {"p05": 0.05, "p10": 0.10, "p50": 0.50, "p95": 0.95}


def _bounded_summary(s: Summary, unbounded_fraction: float, cap_s: float) -> dict[str, float | None]:
    """A RUL or EOL summary (eqs. 20-21) with every figure that rests on a capped draw as None:
    the mean as soon as any draw is unbounded, a percentile whose order statistics (or the one
    it interpolates towards) fall in the capped share at the top, and anything at the cap."""
    # the capped draws are the top unbounded_fraction of the sorted draws; a percentile at level
    # q interpolates the order statistics at q (n - 1) and the next one
    reach = 1.0 - unbounded_fraction - 1.0 / N_DRAWS
    out = _finite_summary(s)
    for key, value in out.items():
        capped = value is not None and value >= cap_s
        if capped or (unbounded_fraction > 0 and (key == "mean" or SUMMARY_LEVELS[key] >= reach)):
            out[key] = None
    return out


def _full_motion_summary(s: Summary, unbounded_fraction: float, cap_s: float) -> dict[str, float | None]:
    """RUL at full motion: its draws reach the cap only where the usage-corrected ones do, but
    how many is not reported, so a percentile is None at the cap and the mean when it lies
    above the p95 (the capped draws' weight)."""
    out = _finite_summary(s)
    for key, value in out.items():
        if value is not None and value >= cap_s:
            out[key] = None
    if unbounded_fraction > 0 and (out["p95"] is None or out["mean"] is None or out["mean"] > out["p95"]):
        out["mean"] = None
    return out


def unbounded_reason(p: LibraryPrognosis) -> str | None:
    """Why some RUL figures are null, or None when every draw reaches end of life."""
    if not p.unbounded_fraction > 0:
        return None
    share = f"{p.unbounded_fraction:.0%} of the RUL draws never reach end of life"
    if not p.moving_fraction.mean >= 0.01:
        return f"{share}: the valve has hardly moved, so its usage barely wears it"
    if p.status == "learning":
        return f"{share}: the wear rate is still being learned and may be too small to end the life"
    if p.trend_slope < 0:
        return f"{share}: the learned wear trend slows wear enough to stop it before end of life"
    return f"{share}: the wear rate is too small to reach end of life"


def prognosis_document(p: LibraryPrognosis, *, rul_cap_s: float) -> dict[str, Any]:
    """The JSON-ready wire form of a library prognosis: plain floats, non-finite numbers and
    RUL/EOL figures resting on capped draws (``rul_cap_s``, the tuning's) as None with
    ``rul_unbounded_reason``, ``trend_slope`` as ``wear_trend_slope`` and the mean/std pairs
    as objects."""
    mf, ms = p.moving_fraction, p.motion_share
    u = p.unbounded_fraction if math.isfinite(p.unbounded_fraction) else 1.0
    return {
        "samples": p.samples, "usage_time_s": _finite(p.usage_time_s), "last_t": _finite(p.last_t),
        "friction": {"mean": _finite(p.friction_mean), "std": _finite(p.friction_std)},
        "wear_rate": {"mean": _finite(p.wear_rate_mean), "std": _finite(p.wear_rate_std)},
        "moving_fraction": {"mean": _finite(mf.mean), "p05": _finite(mf.p05), "p95": _finite(mf.p95)},
        "motion_share": {"mean": _finite(ms.mean), "p05": _finite(ms.p05), "p95": _finite(ms.p95)},
        "steady_speed": {"mean": _finite(p.steady_speed_mean), "std": _finite(p.steady_speed_std)},
        "stroke_time_s": _finite(p.stroke_time_s), "max_stroke_time_s": _finite(p.max_stroke_time_s),
        "rul_s": _bounded_summary(p.rul_s, u, rul_cap_s),
        "rul_full_motion_s": _full_motion_summary(p.rul_full_motion_s, u, rul_cap_s),
        "eol_usage_s": _bounded_summary(p.eol_usage_s, u, p.usage_time_s + rul_cap_s),
        "rul_unbounded_reason": unbounded_reason(p), "converged": p.converged,
        "converged_usage_s": _finite(p.converged_usage_s), "status": p.status,
        "in_domain": p.in_domain, "unbounded_fraction": _finite(p.unbounded_fraction),
        "wear_trend_slope": _finite(p.trend_slope), "interval_factor": _finite(p.interval_factor),
        "lives_interval_scale": _finite(p.lives_interval_scale),
        "friction_growth_ratio": None if p.growth_log_ratio is None else _finite(math.exp(p.growth_log_ratio)),
    }


class MeanStd(BaseModel):
    mean: float | None
    std: float | None


class Fraction(BaseModel):
    model_config = ConfigDict(extra="allow")

    mean: float | None
    p05: float | None = None
    p95: float | None = None


class Quantiles(BaseModel):
    model_config = ConfigDict(extra="allow")

    mean: float | None
    p05: float | None
    p10: float | None = None
    p50: float | None
    p95: float | None


class Prognosis(BaseModel):
    """RUL and EOL are in usage time (eqs. 20-21); ``rul_full_motion_s`` is RUL_100%."""

    model_config = ConfigDict(extra="allow")

    valve_id: str
    model_version: int = Field(description="the valve model's version that filtered the latest batch")
    estimate_model_version: int | None = Field(None, description=(
        "the oldest model version under which any sample of this life's estimate was filtered: below "
        "model_version, the estimate still mixes versions until a replay re-estimates it"))
    surrogate_version: int | None = Field(
        None, description="model version whose surrogate produced the RUL; null: direct simulation")
    life: int = Field(1, description="the valve's life this prognosis belongs to (1 for the first)")
    samples: int = Field(description="samples of this life")
    usage_time_s: float = Field(description="usage time of this life, s")
    last_t: float | None
    friction: MeanStd
    wear_rate: MeanStd
    moving_fraction: Fraction
    motion_share: Fraction = Field(description=(
        "share of usage time that wears the valve as steady full-speed motion would, from how fast the "
        "estimated friction actually grew (may exceed 1); rul_s = rul_full_motion_s / motion_share (eq. 20). "
        "The moving fraction until the estimate is usable"))
    steady_speed: MeanStd = Field(description="rad/s")
    stroke_time_s: float | None
    max_stroke_time_s: float | None = Field(None, description="stroke time at the end-of-life threshold, s")
    rul_s: Quantiles
    rul_full_motion_s: Quantiles
    eol_usage_s: Quantiles
    converged: bool = Field(description="the RUL comes from the learned wear trend: the estimate is usable "
                            "(in the family evaluation, 94-100% of such predictions are within 25% of the "
                            "true RUL; see docs/envelope.md)")
    converged_usage_s: float | None = Field(
        None, description="usage time at which the filter's wear-rate spread first reached 50%, s")
    status: str = Field(description="no_data | learning (RUL served, not yet usable) | tracking | end_of_life")
    in_domain: bool | None = None
    unbounded_fraction: float | None = Field(
        None, description="share of RUL draws that never reach end of life (a wear rate still unknown or a "
                          "learned trend that stops wear); the RUL/EOL mean and the percentiles these "
                          "draws reach are null")
    rul_unbounded_reason: str | None = Field(
        None, description="why some RUL/EOL figures are null; null when every draw reaches end of life")
    usage_rate: UsageRateOut | None = None
    eol_date: EolDate | None = Field(None, description="the RUL projected onto the calendar (telemetry clock as "
                                                       "Unix time) at the observed usage rate")
    wear_trend_slope: float | None = Field(
        None, description="learned change of the wear rate with the log of the friction, dw_b/d ln b, s/rad^2 "
                          "(0: constant wear rate, eq. 26)")
    interval_factor: float | None = Field(
        None, description="what this valve's own forecast record scaled the spreads of a tracking prognosis by: "
                          "how far its earlier EOL forecasts were revised against how much their spreads "
                          "narrowed (below 1: the intervals are narrowed; 1 while learning and before there is "
                          "a record; widened where friction_growth_ratio departs from 1 beyond its noise; "
                          "see docs/api.md)")
    lives_interval_scale: float | None = Field(
        None, description="the model's tuning.lives_interval_scale this tracking prognosis's spreads were scaled "
                          "by (set from the model's ended lives; 1 while learning and until it is set)")
    friction_growth_ratio: float | None = Field(
        None, description="how much the friction measured on full-voltage strokes grew over the latest half of "
                          "this valve's record against what its tracking prognoses predicted (1: as predicted; "
                          "0.95: 5% slower, the RUL is likely longer than the mean says); null before there is "
                          "such a record")
    ne107: Ne107 | None = Field(None, description="NAMUR NE 107 status (as of the batch; GET adds stale telemetry)")


class ReplayStatus(BaseModel):
    """Where the re-estimation of a valve's current life under a new model version stands."""

    id: int
    state: str = Field(description="queued | running | done | refused | superseded | failed")
    model_version: int = Field(description="the model version the life is replayed under")
    reason: str = Field(description="model_change (the worker, after the version's surrogate was ready) "
                                    "| request (POST /valves/{id}/replay or valve-health replay)")
    batches_done: int = Field(description="stored batches replayed so far")
    batches_total: int | None = Field(description="the life's stored batches when last counted (live batches "
                                                  "keep arriving until the swap)")
    progress: float | None = Field(description="batches_done / batches_total, 0-1")
    message: str | None = Field(description="why it was refused, superseded or failed")
    created_at: datetime
    finished_at: datetime | None


class LatestPrognosis(Prognosis):
    """The latest prognosis (``GET /valves/{id}/prognosis``): with where a replay of its life stands."""

    replay: ReplayStatus | None = Field(description=(
        "the latest re-estimation of this life under a new model version (null: none); "
        "GET /valves/{id}/replay shows the job"))


class UsageRateOut(BaseModel):
    usage_h_per_day: float | None = Field(description="observed usage hours per calendar day of the telemetry clock")
    std_h_per_day: float | None = Field(description="spread of the daily rates; null until two days are complete")
    days: int = Field(description="complete days counted")
    high: float | None = Field(description="the high rate (mean + 2 std), usage s per calendar s")


class EolDate(BaseModel):
    p05: str | None = Field(description="RUL p05 at the high usage rate, ISO 8601 UTC")
    p50: str | None = Field(description="RUL p50 at the mean usage rate")
    p95: str | None = Field(description="RUL p95 at the low usage rate")


class Snapshot(BaseModel):
    last_t: float
    usage_time_s: float
    samples: int
    model_version: int
    life: int
    prognosis: Prognosis


class History(BaseModel):
    valve_id: str
    items: list[Snapshot]
    next_since: float | None = Field(
        None, description="pass as since= to get the next page; null when this page is the last")
