"""From a library prognosis to what the service stores and returns: JSON-safe numbers, the
summary columns used for sorting, and RUL quantiles between the reported ones.

The library reports the RUL's p05, p50 and p95. Other quantiles (p10 for the default
maintenance rule, or any ``confidence``) are interpolated in normal-score space between the
two neighbouring reported quantiles, which is exact when the RUL is normally distributed.
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Any

from sqlalchemy import ColumnElement

_Z = NormalDist().inv_cdf
Z05 = _Z(0.05)
Z95 = _Z(0.95)


def json_safe(value: Any) -> Any:
    """Non-finite floats -> None (JSON has no inf/nan; PostgreSQL JSONB rejects them)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return json_safe(value.item())
    return value


def interpolation_weight(quantile: float) -> tuple[str, str, float]:
    """For quantile q in [0.05, 0.95]: (lower key, upper key, weight) with
    value = lower + weight * (upper - lower)."""
    if not 0.05 <= quantile <= 0.95:
        raise ValueError(f"quantile must be within 0.05..0.95, was {quantile!r}")
    z = _Z(quantile) if 0.0 < quantile < 1.0 else 0.0
    if quantile <= 0.5:
        return "p05", "p50", (z - Z05) / (0.0 - Z05)
    return "p50", "p95", z / Z95


def rul_quantile(rul: dict[str, Any], quantile: float) -> float | None:
    lo_key, hi_key, w = interpolation_weight(quantile)
    lo, hi = rul.get(lo_key), rul.get(hi_key)
    if lo is None or hi is None:
        return None
    if lo == hi:
        return float(lo)
    return float(lo + w * (hi - lo))


def quantile_expression(quantile: float, columns: dict[str, Any]) -> ColumnElement[float]:
    """The same interpolation as a SQL expression over the summary columns."""
    lo_key, hi_key, w = interpolation_weight(quantile)
    lo, hi = columns[lo_key], columns[hi_key]
    if w == 0.0:
        return lo
    if w == 1.0:
        return hi
    return lo + (hi - lo) * w


def summary_columns(prognosis: dict[str, Any]) -> dict[str, Any]:
    """Valve columns denormalized from a (JSON-safe) prognosis."""
    rul = prognosis.get("rul_s") or {}
    return {
        "rul_mean_s": rul.get("mean"),
        "rul_p05_s": rul.get("p05"),
        "rul_p10_s": rul_quantile(rul, 0.10),
        "rul_p50_s": rul.get("p50"),
        "rul_p95_s": rul.get("p95"),
        "status": prognosis.get("status"),
        "converged": prognosis.get("converged"),
    }


def summary_from_row(valve) -> dict[str, Any] | None:
    """The list/maintenance view of a valve's latest prognosis."""
    if valve.prognosis is None:
        return None
    return {
        "model_version": valve.model_version,
        "status": valve.status,
        "converged": valve.converged,
        "rul_s": {"mean": valve.rul_mean_s, "p05": valve.rul_p05_s, "p10": valve.rul_p10_s,
                  "p50": valve.rul_p50_s, "p95": valve.rul_p95_s},
    }
