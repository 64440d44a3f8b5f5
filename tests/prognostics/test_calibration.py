"""A valve's interval calibration from its forecasts' revisions and its friction's growth
(prognostics.calibration)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import FilterTuning, ValveParams, ingest, ingest_and_predict_many, initial_estimate, predict
from prognostics.calibration import (
    CHECK_FROM, FIRST_SPACING_S, LAG, MAX_FACTOR, MAX_RECORDS, MIN_CHECK_POINTS, MIN_FACTOR, PRIOR_WEIGHT, Z90,
    ForecastRecord, GrowthCheck, GrowthRecord, checked_factor, forecast_spread_s,
)
from prognostics.estimate import ValveEstimate, record_forecast
from prognostics.simulate import Scenario, simulate


def _record(usage_s, eol_s, spread_s) -> ForecastRecord:
    record = ForecastRecord()
    for u, e, s in zip(usage_s, eol_s, spread_s):
        record = record.add(u, e, s)
    return record


def _expected_factor(mean_ratio: float, first_u: float, latest_u: float) -> float:
    stretches = math.log(latest_u / first_u) / math.log(1.0 / LAG)
    return math.sqrt((PRIOR_WEIGHT + stretches * mean_ratio) / (PRIOR_WEIGHT + stretches))


def test_no_record_and_a_single_forecast_leave_the_spread_as_modelled():
    assert ForecastRecord().factor() == 1.0
    assert ForecastRecord().add(100.0, 5000.0, 300.0).factor() == 1.0


@pytest.mark.parametrize("c", [0.5, 1.0, 2.0])
def test_revisions_of_c_times_the_narrowing_give_the_shrunk_factor_exactly(c):
    # every earlier forecast revised by exactly c * sqrt(s_k^2 - s^2): the mean ratio is c^2
    usage = 600.0 * np.arange(1, 31)
    spread = 2000.0 - 50.0 * np.arange(30)
    latest_u, latest_s, latest_e = usage[-1], spread[-1], 10_000.0
    eol = latest_e - c * np.sqrt(spread**2 - latest_s**2)
    eol[-1] = latest_e
    record = _record(usage, eol, spread)
    assert record.latest == (latest_u, latest_e, latest_s)
    want = _expected_factor(c * c, usage[0], latest_u)
    assert record.factor() == pytest.approx(want, rel=1e-12)


def test_forecasts_never_revised_shrink_the_factor_to_the_prior_share():
    usage = 600.0 * np.arange(1, 31)
    spread = 2000.0 - 50.0 * np.arange(30)
    record = _record(usage, np.full(30, 9000.0), spread)
    assert record.factor() == pytest.approx(_expected_factor(0.0, usage[0], usage[-1]), rel=1e-12)
    assert record.factor() < 0.6


def test_the_factor_stays_within_its_bounds():
    usage = 600.0 * np.arange(1, 200)
    spread = np.full(usage.size, 100.0)
    spread[-1] = 99.0  # barely narrower: any revision is a huge ratio
    eol = 1e5 + np.random.default_rng(3).normal(0.0, 1e4, usage.size)
    assert _record(usage, eol, spread).factor() == MAX_FACTOR
    spread = np.linspace(1e6, 1.0, usage.size)
    assert _record(usage, np.full(usage.size, 5e4), spread).factor() >= MIN_FACTOR


def test_martingale_forecasts_with_spreads_c_times_too_narrow_measure_about_c():
    # forecasts of one EOL each revised by an independent innovation whose variance is c^2
    # times the narrowing of the modelled spread: over many valves, the factor's square
    # averages the shrunk c^2
    rng = np.random.default_rng(7)
    c, n = 1.8, 60
    usage = 600.0 * np.arange(1, n + 1)
    spread = 3000.0 * (1.0 - usage / (1.3 * usage[-1]))
    innovations_std = c * np.sqrt(spread[:-1] ** 2 - spread[1:] ** 2)
    got = []
    for _ in range(400):
        steps = rng.normal(0.0, innovations_std)
        eol = 20_000.0 + np.concatenate([[0.0], np.cumsum(steps)])
        got.append(_record(usage, eol, spread).factor() ** 2)
    # the kept forecasts after thinning, each compared with the latest
    assert np.mean(got) == pytest.approx(_expected_factor(c * c, usage[0], usage[-1]) ** 2, rel=0.1)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(1.0, 5000.0), min_size=1, max_size=400))
def test_the_history_stays_bounded_sorted_and_keeps_its_first_forecast(steps):
    usage = np.cumsum(steps)
    record = _record(usage, usage + 1e4, np.full(usage.size, 10.0))
    assert 1 <= len(record.usage_s) <= MAX_RECORDS
    assert record.usage_s[0] == usage[0]
    assert all(b - a >= FIRST_SPACING_S for a, b in zip(record.usage_s, record.usage_s[1:]))
    assert record.latest[0] == usage[-1]
    assert ForecastRecord.from_dict(record.to_dict()) == record


def test_a_halved_spread_starts_a_new_record():
    usage = 600.0 * np.arange(1, 21)
    spread = np.full(20, 1000.0)
    spread[12:] = 400.0  # the model changed at the 13th forecast
    eol = 1e5 + 50.0 * np.arange(20)
    record = _record(usage, eol, spread)
    assert record.usage_s == tuple(usage[12:]) and record.spacing_s == FIRST_SPACING_S
    assert _record(usage[:13], eol[:13], np.full(13, 1000.0) * 0.99 ** np.arange(13)).usage_s == tuple(usage[:13])
    # the fresh record's first forecasts were all made after the change: its factor is its own
    assert record.factor() == _record(usage[12:], eol[12:], spread[12:]).factor()


def test_forecast_spread_is_a_normals_std_from_its_90_percent_interval():
    assert forecast_spread_s(-1.6448536269514722, 1.6448536269514722) == pytest.approx(1.0, rel=1e-15)


P = ValveParams()
T = FilterTuning()


def _life_batches(seconds: float = 5400.0, batch_s: float = 60.0):
    sim = simulate(Scenario("friction", 3e-3, 0.0, 0.9, duration_s=seconds), P, rng=np.random.default_rng(11))
    tel, per = sim.telemetry, int(batch_s / 0.1)
    return [(tel.t_s[s:s + per], tel.command_ma[s:s + per], tel.position_deg[s:s + per])
            for s in range(0, tel.t_s.size, per)]


def test_the_service_path_records_each_tracking_prognosis_and_the_next_prediction_uses_it():
    est_many = est_plain = initial_estimate(P, T)
    factors, recorded = [], 0
    for t, u, y in _life_batches():
        (res, prog), = ingest_and_predict_many([(P, T, None, est_many, t, u, y)])
        # oracle: ingest, predict, then record_forecast by hand
        plain = ingest(P, T, est_plain, t, u, y).estimate
        plain_prog = predict(P, T, None, plain)
        est_plain = record_forecast(plain, plain_prog)
        assert prog == plain_prog
        assert res.estimate.to_dict() == est_plain.to_dict()
        est_many = res.estimate
        if prog.status == "tracking" and prog.unbounded_fraction == 0:
            recorded += 1
            assert est_many.forecasts.latest == pytest.approx(
                (prog.usage_time_s, prog.usage_time_s + prog.rul_s.p50,
                 forecast_spread_s(prog.rul_s.p05, prog.rul_s.p95) / prog.interval_factor), rel=1e-12)
            factors.append(prog.interval_factor)
        elif prog.status == "learning":
            assert prog.interval_factor == 1.0
    assert recorded > 20
    # once there is a record, the factor departs from 1 (the record measures something)
    assert factors[0] == 1.0 and any(f != 1.0 for f in factors)


def test_learning_prognoses_are_not_recorded():
    est = initial_estimate(P, T)
    t, u, y = _life_batches(seconds=120.0)[0]
    res = ingest(P, T, est, t, u, y)
    prog = predict(P, T, None, res.estimate)
    assert prog.status == "learning"
    assert record_forecast(res.estimate, prog) is res.estimate


# ---- the growth check: the runs' friction against the growth the prognoses predicted ----


def _growth_record(usage_s, log_b, rate, var=1e-8) -> GrowthRecord:
    record = GrowthRecord()
    for u, y, g in zip(usage_s, log_b, rate):
        record = record.add(float(u), float(y), var, float(g))
    return record


def _linear_rate_life(kappa: float, n: int = 200, spacing_s: float = 60.0):
    """A predicted growth rate linear in usage (trapezoids integrate it exactly) and a friction
    that grew at exactly ``kappa`` times it: ln b = ln b0 + kappa * (a u + c u^2 / 2)."""
    usage = spacing_s * np.arange(1, n + 1)
    a, c = 2e-5, 1e-9
    rate = a + c * usage
    grown = a * (usage - usage[0]) + 0.5 * c * (usage**2 - usage[0] ** 2)
    return usage, math.log(1.2) + kappa * grown, rate


@pytest.mark.parametrize("kappa", [0.9, 1.0, 1.07])
def test_a_friction_growing_kappa_times_the_prediction_gives_ln_kappa_exactly(kappa):
    usage, log_b, rate = _linear_rate_life(kappa)
    record = _growth_record(usage, log_b, rate)
    assert len(record.usage_s) <= MAX_RECORDS + 1 and record.spacing_s > FIRST_SPACING_S  # thinned on the way
    check = record.check()
    assert check.log_ratio == pytest.approx(math.log(kappa), abs=1e-9)
    # no scatter about the line: the variance is the runs' own error at the two ends
    first = next(u for u in record.usage_s if u >= CHECK_FROM * usage[-1])
    span = record.latest[3] - record.predicted[record.usage_s.index(first)]
    assert check.log_ratio_var == pytest.approx(2e-8 / span**2 / kappa**2, rel=1e-6)


def test_the_check_looks_at_the_latest_half_of_the_record_only():
    usage, log_b, rate = _linear_rate_life(0.95)
    early = usage < 0.4 * usage[-1]
    # a different valve's growth before 40% of the record changes nothing
    log_b_other = np.where(early, log_b + 0.3 * np.sin(usage), log_b)
    assert _growth_record(usage, log_b_other, rate).check() == _growth_record(usage, log_b, rate).check()


@settings(max_examples=50, deadline=None)
@given(offset=st.floats(-2.0, 2.0), scale=st.floats(0.2, 5.0), seed=st.integers(0, 2**32 - 1))
def test_a_shared_friction_offset_changes_nothing_and_a_rate_scaled_by_lambda_moves_the_ratio_by_its_log(
        offset, scale, seed):
    usage, log_b, rate = _linear_rate_life(1.0)
    log_b = log_b + np.random.default_rng(seed).normal(0.0, 2e-3, usage.size)
    base = _growth_record(usage, log_b, rate).check()
    shifted = _growth_record(usage, log_b + offset, rate).check()
    assert shifted.log_ratio == pytest.approx(base.log_ratio, abs=1e-9)
    assert shifted.log_ratio_var == pytest.approx(base.log_ratio_var, rel=1e-6)
    scaled = _growth_record(usage, log_b, rate * scale).check()
    assert scaled.log_ratio == pytest.approx(base.log_ratio - math.log(scale), abs=1e-9)


def test_no_check_before_enough_points_or_where_the_friction_did_not_grow():
    usage, log_b, rate = _linear_rate_life(1.0, n=MIN_CHECK_POINTS - 1)
    assert GrowthRecord().check() is None
    assert _growth_record(usage, log_b, rate).check() is None
    usage, log_b, rate = _linear_rate_life(1.0, n=40)
    assert _growth_record(usage, log_b, rate).check() is not None
    assert _growth_record(usage, log_b[::-1], rate).check() is None  # ln b fell as growth was predicted


def test_the_growth_record_survives_its_stored_form():
    usage, log_b, rate = _linear_rate_life(0.97, n=80)
    record = _growth_record(usage, log_b, rate)
    assert GrowthRecord.from_dict(record.to_dict()) == record


def test_the_checked_factor_holds_the_offset_beyond_its_noise_inside_the_90_percent_interval():
    check = GrowthCheck(log_ratio=math.log(1.05), log_ratio_var=1e-4)
    offset = math.sqrt(math.log(1.05) ** 2 - 1e-4)
    assert checked_factor(0.8, check, 0.02, 0.7) == pytest.approx(math.hypot(0.8, offset / (Z90 * 0.7 * 0.02)),
                                                                  rel=1e-12)
    # within its noise, or with no record to size it against, the factor is the revisions' alone
    assert checked_factor(0.8, GrowthCheck(math.log(1.05), 0.01), 0.02, 0.7) == 0.8
    assert checked_factor(0.8, None, 0.02, 0.7) == 0.8
    assert checked_factor(0.8, check, None, 0.7) == 0.8
    assert checked_factor(0.8, GrowthCheck(math.log(2.0), 0.0), 0.001, 0.7) == MAX_FACTOR


def test_a_tracking_prognosis_is_checked_against_its_growth_record_and_recorded_in_it():
    est = initial_estimate(P, T)
    for t, u, y in _life_batches(seconds=3000.0):  # the valve reaches end of life at 3,240 s
        (res, prog), = ingest_and_predict_many([(P, T, None, est, t, u, y)])
        if prog.status == "tracking" and prog.growth_check_point is not None:
            # the record's latest point is this prognosis's: usage, the runs' ln b and its
            # variance, and the growth rate predicted now
            assert res.estimate.growth_record.latest[0] == prog.usage_time_s
            assert res.estimate.growth_record.latest[1:3] == prog.growth_check_point[:2]
            assert res.estimate.growth_record.latest[4] == prog.growth_check_point[2]
        est = res.estimate
    assert prog.status == "tracking" and prog.growth_check_point is not None
    assert len(est.growth_record.usage_s) > MIN_CHECK_POINTS
    # a record whose friction grew 10% slower than predicted widens the next prognosis
    u_now, lnb_now, var_now, _, g_now = est.growth_record.latest
    usage = np.linspace(0.4 * u_now, u_now, 20)
    rate = np.full(20, g_now)
    slow = _growth_record(usage, lnb_now + 0.9 * g_now * (usage - u_now), rate, var=var_now)
    widened = predict(P, T, None, replace(est, growth_record=slow))
    plain = predict(P, T, None, replace(est, growth_record=GrowthRecord()))
    expected = checked_factor(est.forecasts.factor(), slow.check(), est.forecasts.relative_spread(), T.interval_scale)
    assert slow.check().log_ratio == pytest.approx(math.log(0.9), abs=1e-9)
    assert widened.interval_factor == pytest.approx(expected, rel=1e-12) and expected > plain.interval_factor
    assert plain.interval_factor == est.forecasts.factor()
    assert widened.growth_log_ratio == slow.check().log_ratio and plain.growth_log_ratio is None
    assert widened.rul_s.p95 - widened.rul_s.p05 > plain.rul_s.p95 - plain.rul_s.p05


def test_an_estimate_stored_before_the_growth_record_starts_one():
    est = initial_estimate(P, T)
    for t, u, y in _life_batches(seconds=1200.0):
        est = ingest_and_predict_many([(P, T, None, est, t, u, y)])[0][0].estimate
    stored = est.to_dict()
    del stored["growth_record"]
    assert ValveEstimate.from_dict(stored).growth_record == GrowthRecord()
    assert ValveEstimate.from_dict(est.to_dict()).to_dict() == est.to_dict()
    assert ValveEstimate.from_dict(est.to_dict()).growth_record == est.growth_record != GrowthRecord()


def _check_reference(record: GrowthRecord) -> GrowthCheck | None:
    """``GrowthRecord.check`` as it was, its sums over generators: the oracle of the list form."""
    if record.latest is None:
        return None
    u, lnb, lnb_var, grown, _ = record.latest
    first = next((i for i, uk in enumerate(record.usage_s) if uk >= CHECK_FROM * u), len(record.usage_s))
    last = len(record.usage_s) - (1 if record.usage_s and record.usage_s[-1] >= u else 0)
    xs = record.predicted[first:last] + (grown,)
    ys = record.log_friction[first:last] + (lnb,)
    n = len(xs)
    if n < MIN_CHECK_POINTS or not xs[-1] > xs[0]:
        return None
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
    if not slope > 0.0:
        return None
    scatter = sum((y - my - slope * (x - mx)) ** 2 for x, y in zip(xs, ys)) / (n - 2)
    ends = (record.log_friction_var[first] if first < last else lnb_var) + lnb_var
    var = max(scatter / sxx, ends / (xs[-1] - xs[0]) ** 2)
    return GrowthCheck(log_ratio=math.log(slope), log_ratio_var=var / (slope * slope))


@settings(max_examples=200, deadline=None)
@given(points=st.lists(st.tuples(st.floats(1.0, 600.0), st.floats(-0.02, 0.05), st.floats(1e-8, 1e-3),
                                 st.floats(-1e-5, 1e-4)), min_size=0, max_size=80))
def test_growth_check_equals_its_reference_bit_for_bit(points):
    record, u, lnb = GrowthRecord(), 0.0, 0.0
    for du, dlnb, var, rate in points:
        u, lnb = u + du, lnb + dlnb
        record = record.add(u, lnb, var, rate)
        assert repr(record.check()) == repr(_check_reference(record))


def test_the_lives_scale_narrows_tracking_intervals_and_the_record_does_not_see_it():
    """The same life at lives_interval_scale 1 and 0.5: the recorded spreads are divided by the
    prognosis's lives scale as by its own factor, so the valve's factor stays what it was and
    the intervals come out about half as wide."""
    half = replace(T, lives_interval_scale=0.5)
    est_one = est_half = initial_estimate(P, T)
    widths, factors = [], []
    for t, u, y in _life_batches():
        (r1, p1), = ingest_and_predict_many([(P, T, None, est_one, t, u, y)])
        (r2, p2), = ingest_and_predict_many([(P, half, None, est_half, t, u, y)])
        est_one, est_half = r1.estimate, r2.estimate
        assert p1.lives_interval_scale == 1.0
        if p2.status == "learning":  # intervals from the filter alone: no scale of any kind
            assert p2.lives_interval_scale == 1.0 and p2.rul_s == p1.rul_s
            continue
        assert p2.lives_interval_scale == 0.5
        if p2.status == "tracking" and p2.unbounded_fraction == 0:
            assert est_half.forecasts.latest[2] == pytest.approx(
                forecast_spread_s(p2.rul_s.p05, p2.rul_s.p95) / (p2.interval_factor * 0.5), rel=1e-12)
            widths.append((p2.rul_s.p95 - p2.rul_s.p05) / (p1.rul_s.p95 - p1.rul_s.p05))
            factors.append(p2.interval_factor / p1.interval_factor)
    assert len(widths) > 20
    assert 0.45 < float(np.median(widths)) < 0.55
    assert max(abs(f - 1.0) for f in factors) < 0.05
