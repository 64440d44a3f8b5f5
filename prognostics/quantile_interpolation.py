"""RUL quantiles between the ones the library reports (p05, p50, p95): the weight that
interpolates a quantile in normal-score space between its two reported neighbours, exact when
the RUL is normally distributed (used for any ``confidence`` of the maintenance rule)."""

from __future__ import annotations

from statistics import NormalDist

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
