"""Quantile interpolation between the library's p05/p50/p95 is exact for a normal RUL."""

from __future__ import annotations

from statistics import NormalDist

import pytest
from hypothesis import given
from hypothesis import strategies as st

from prognostics.quantile_interpolation import interpolation_weight


def _at(rul: dict[str, float], q: float) -> float:
    lo, hi, w = interpolation_weight(q)
    return rul[lo] + w * (rul[hi] - rul[lo])


@given(mu=st.floats(1e2, 1e7), rel_sigma=st.floats(1e-3, 0.3), q=st.floats(0.05, 0.95))
def test_exact_for_a_normal_distribution(mu, rel_sigma, q):
    dist = NormalDist(mu, mu * rel_sigma)
    rul = {k: dist.inv_cdf(p) for k, p in (("p05", 0.05), ("p50", 0.5), ("p95", 0.95))}
    assert _at(rul, q) == pytest.approx(dist.inv_cdf(q), rel=1e-9)


def test_reported_quantiles_come_back_and_order_is_kept():
    assert interpolation_weight(0.05) == ("p05", "p50", 0.0)
    assert interpolation_weight(0.5) == ("p05", "p50", 1.0)
    assert interpolation_weight(0.95) == ("p50", "p95", pytest.approx(1.0))
    rul = {"p05": 100.0, "p50": 400.0, "p95": 2000.0}  # skewed
    values = [_at(rul, q) for q in (0.05, 0.1, 0.3, 0.5, 0.7, 0.9, 0.95)]
    assert values == sorted(values)


@pytest.mark.parametrize("q", [0.0, 0.01, 0.99, 1.0])
def test_outside_the_reported_range_is_refused(q):
    with pytest.raises(ValueError, match=repr(q)):
        interpolation_weight(q)
