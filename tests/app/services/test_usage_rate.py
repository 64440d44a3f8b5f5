"""Daily usage-rate statistics and the calendar projection of the RUL."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.services.usage_rate import DAY_S, UsageRate, calendar_date, calendar_projection, rate_bounds

T0 = 1_700_000_000.0


def _run(daily_hours: list[float], batches_per_day: int = 24) -> tuple[UsageRate, float, float]:
    """A valve that uses daily_hours[d] hours on day d, reported in even batches."""
    rate, usage, t = UsageRate.start(T0, 0.0), 0.0, T0
    for hours in daily_hours:
        for _ in range(batches_per_day):
            t += DAY_S / batches_per_day
            usage += hours * 3600 / batches_per_day
            rate = rate.advance(t, usage)
    return rate, t, usage


def test_daily_rates_give_mean_and_spread():
    rate, t, usage = _run([2.0, 4.0, 6.0])
    mean, std = rate.rate(t, usage)
    assert rate.days == 3
    assert mean * 24 == pytest.approx(4.0) and std * 24 == pytest.approx(2.0)


def test_before_two_days_the_overall_rate_without_spread():
    rate, t, usage = _run([12.0], batches_per_day=4)
    assert rate.rate(t, usage) == (pytest.approx(0.5), None)
    half = UsageRate.start(T0, 0.0).advance(T0 + 3600, 1800.0)
    assert half.rate(T0 + 3600, 1800.0) == (0.5, None) and half.days == 0


def test_a_gap_spreads_its_usage_over_the_days_it_spans():
    rate = UsageRate.start(T0, 0.0).advance(T0 + 3 * DAY_S, 3 * 6 * 3600.0)  # 6 h/day, one report
    mean, std = rate.rate(T0 + 3 * DAY_S, 3 * 6 * 3600.0)
    assert rate.days == 3 and mean * 24 == pytest.approx(6.0) and std == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.0, 24.0), min_size=2, max_size=20))
def test_mean_of_daily_rates_is_the_total_rate(daily_hours):
    rate, t, usage = _run(daily_hours, batches_per_day=3)
    mean, std = rate.rate(t, usage)
    assert mean * 24 == pytest.approx(sum(daily_hours) / len(daily_hours), abs=1e-9)
    assert std >= 0 and min(daily_hours) - 1e-9 <= mean * 24 <= max(daily_hours) + 1e-9


def test_projection_divides_the_rul_by_the_rate_bounds():
    rate, t, usage = _run([2.0, 4.0, 6.0])
    mean, std = rate.rate(t, usage)
    low, high = rate_bounds(mean, std)
    assert (low, high) == (pytest.approx(0.01 * mean), pytest.approx(mean + 2 * std))  # mean - 2 std = 0: floored
    doc = calendar_projection(rate, last_t=t, usage_s=usage, rul_s={"p05": 36000.0, "p50": 72000.0, "p95": None})
    assert doc["usage_rate"]["usage_h_per_day"] == pytest.approx(4.0) and doc["usage_rate"]["days"] == 3
    assert doc["eol_date"]["p50"] == calendar_date(t + 72000.0 / mean)
    assert doc["eol_date"]["p05"] == calendar_date(t + 36000.0 / high)
    assert doc["eol_date"]["p95"] is None  # an unbounded p95 has no date


def test_calendar_date_is_iso_utc_or_none():
    assert calendar_date(0.0) == "1970-01-01T00:00:00Z"
    assert calendar_date(math.inf) is None and calendar_date(1e300) is None and calendar_date(None) is None


def test_to_dict_holds_every_field_as_asdict_does():
    from dataclasses import asdict

    rate = UsageRate.start(100.0, 5.0).advance(100.0 + 3 * 86400.0 + 7.0, 9000.0)
    assert rate.to_dict() == asdict(rate) and list(rate.to_dict()) == list(asdict(rate))
    assert UsageRate.from_dict(rate.to_dict()) == rate
