"""RUL quantiles between the ones the library reports (p05, p50, p95).

Other quantiles (p10 for the default maintenance rule, or any ``confidence``) are interpolated
in normal-score space between the two neighbouring reported quantiles, which is exact when the
RUL is normally distributed. Used in Python (summary columns) and in SQL (the due query).
"""

from __future__ import annotations

from statistics import NormalDist
from typing import Any

_Z = NormalDist().inv_cdf
Z05 = _Z(0.05)
Z95 = _Z(0.95)


def interpolation_weight(quantile: float) -> tuple[str, str, float]:
    """For quantile q in [0.05, 0.95]: (lower key, upper key, weight) with
    value = lower + weight * (upper - lower)."""
    if not 0.05 <= quantile <= 0.95:
        raise ValueError(f"quantile must be within 0.05..0.95, was {quantile!r}")
    z = _Z(quantile)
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


def interpolate(quantile: float, values: dict[str, Any]) -> Any:
    """The same interpolation over anything supporting + - * (e.g. SQL column expressions)."""
    lo_key, hi_key, w = interpolation_weight(quantile)
    lo, hi = values[lo_key], values[hi_key]
    if w == 0.0:
        return lo
    if w == 1.0:
        return hi
    return lo + (hi - lo) * w
