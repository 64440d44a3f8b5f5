"""A valve's interval calibration from its forecasts' revisions (prognostics.calibration)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import FilterTuning, ValveParams, ingest, ingest_and_predict_many, initial_estimate, predict
from prognostics.calibration import (
    FIRST_SPACING_S, LAG, MAX_FACTOR, MAX_RECORDS, MIN_FACTOR, PRIOR_WEIGHT, ForecastRecord, forecast_spread_s,
)
from prognostics.estimate import record_forecast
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
