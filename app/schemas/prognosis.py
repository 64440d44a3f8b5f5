"""The prognosis as the API returns it: the wire form of the library's ``Prognosis``
(``prognosis_document``) plus valve_id and model_version. Non-finite numbers (e.g. an
unbounded RUL) are sent as null."""

from __future__ import annotations

import math
from typing import Any

from prognostics import Prognosis as LibraryPrognosis
from prognostics.rul import Summary
from pydantic import BaseModel, ConfigDict, Field


def _finite(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def _finite_summary(s: Summary) -> dict[str, float | None]:
    return {k: _finite(v) for k, v in s.as_dict().items()}


def prognosis_document(p: LibraryPrognosis) -> dict[str, Any]:
    """The JSON-ready wire form of a library prognosis: plain floats, non-finite numbers as
    None, ``trend_slope`` as ``wear_trend_slope`` and the mean/std pairs as objects."""
    mf, ms = p.moving_fraction, p.motion_share
    return {
        "samples": p.samples, "usage_time_s": _finite(p.usage_time_s), "last_t": _finite(p.last_t),
        "friction": {"mean": _finite(p.friction_mean), "std": _finite(p.friction_std)},
        "wear_rate": {"mean": _finite(p.wear_rate_mean), "std": _finite(p.wear_rate_std)},
        "moving_fraction": {"mean": _finite(mf.mean), "p05": _finite(mf.p05), "p95": _finite(mf.p95)},
        "motion_share": {"mean": _finite(ms.mean), "p05": _finite(ms.p05), "p95": _finite(ms.p95)},
        "steady_speed": {"mean": _finite(p.steady_speed_mean), "std": _finite(p.steady_speed_std)},
        "stroke_time_s": _finite(p.stroke_time_s), "max_stroke_time_s": _finite(p.max_stroke_time_s),
        "rul_s": _finite_summary(p.rul_s), "rul_full_motion_s": _finite_summary(p.rul_full_motion_s),
        "eol_usage_s": _finite_summary(p.eol_usage_s), "converged": p.converged,
        "converged_usage_s": _finite(p.converged_usage_s), "status": p.status,
        "in_domain": p.in_domain, "unbounded_fraction": _finite(p.unbounded_fraction),
        "wear_trend_slope": _finite(p.trend_slope),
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
    model_version: int
    surrogate_version: int | None = Field(
        None, description="model version whose surrogate produced the RUL; null: direct simulation")
    samples: int
    usage_time_s: float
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
        None, description="share of RUL draws that never reach end of life (a learned trend that stops wear; capped RUL)")
    wear_trend_slope: float | None = Field(
        None, description="learned change of the wear rate with friction, dw_b/db (0: constant wear rate, eq. 26)")


class Snapshot(BaseModel):
    last_t: float
    usage_time_s: float
    samples: int
    model_version: int
    prognosis: Prognosis


class History(BaseModel):
    valve_id: str
    items: list[Snapshot]
    next_since: float | None = Field(
        None, description="pass as since= to get the next page; null when this page is the last")
