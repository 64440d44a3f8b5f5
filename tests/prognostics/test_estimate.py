"""ingest/predict: pure values, batching invariance, gaps, validation, persistence."""

import math
from dataclasses import replace
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import (
    FilterTuning,
    TelemetryError,
    ValveEstimate,
    ValveParams,
    fit_surrogate,
    ingest,
    ingest_and_predict_many,
    ingest_many,
    initial_estimate,
    predict,
)
from prognostics.simulate import Scenario, simulate

P = ValveParams()
T = FilterTuning()


@pytest.fixture(scope="module")
def sim():
    return simulate(Scenario("s", 2e-3, 0.0, 0.7, duration_s=900.0), P, rng=np.random.default_rng(7))


def run(est, tel, cuts):
    edges = [0, *cuts, tel.t_s.size]
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            est = ingest(P, T, est, tel.t_s[a:b], tel.command_ma[a:b], tel.position_deg[a:b]).estimate
    return est


def assert_same(a: ValveEstimate, b: ValveEstimate):
    np.testing.assert_allclose(a.filter.mean, b.filter.mean, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a.filter.cov, b.filter.cov, rtol=1e-10, atol=1e-18)
    assert a.samples == b.samples and a.filter.converged == b.filter.converged
    assert a.usage.usage_s == pytest.approx(b.usage.usage_s, rel=1e-12)
    assert a.usage.moving_s == pytest.approx(b.usage.moving_s, rel=1e-12)
    assert a.trend.n == b.trend.n
    for name in ("growth", "exposure", "usage_s", "total_exposure", "block_m2"):
        assert getattr(a.growth, name) == pytest.approx(getattr(b.growth, name), rel=1e-9, abs=1e-15), name
    assert a.growth.blocks == b.growth.blocks


@settings(max_examples=10, deadline=None)
@given(cuts=st.lists(st.integers(1, 8999), max_size=8, unique=True))
def test_batched_ingestion_equals_an_uninterrupted_run(sim, cuts):
    whole = run(initial_estimate(P, T), sim.telemetry, [])
    pieces = run(initial_estimate(P, T), sim.telemetry, sorted(cuts))
    assert_same(pieces, whole)


def test_persisting_between_batches_changes_nothing(sim):
    tel = sim.telemetry
    est = initial_estimate(P, T)
    for a in range(0, tel.t_s.size, 1000):
        est = ValveEstimate.from_dict(est.to_dict())
        est = ingest(P, T, est, tel.t_s[a:a + 1000], tel.command_ma[a:a + 1000], tel.position_deg[a:a + 1000]).estimate
    assert_same(est, run(initial_estimate(P, T), tel, []))


def test_ingest_does_not_mutate_its_inputs(sim):
    tel = sim.telemetry
    est = initial_estimate(P, T)
    before = est.to_dict()
    t = tel.t_s[:500].copy()
    ingest(P, T, est, t, tel.command_ma[:500], tel.position_deg[:500])
    assert est.to_dict() == before
    np.testing.assert_array_equal(t, tel.t_s[:500])


def test_gap_is_not_usage_and_keeps_the_damage_estimate(sim):
    """Drop a minute of telemetry (the logger was down while the valve kept working)."""
    tel = sim.telemetry
    est = run(initial_estimate(P, T), tel, [])
    sl = slice(0, 6000)
    before = ingest(P, T, initial_estimate(P, T), tel.t_s[sl], tel.command_ma[sl], tel.position_deg[sl]).estimate
    after_sl = slice(6600, 6650)
    res = ingest(P, T, before, tel.t_s[after_sl], tel.command_ma[after_sl], tel.position_deg[after_sl])
    assert res.usage_dt_s[0] == 0.0
    assert res.estimate.usage_time_s == pytest.approx(before.usage_time_s + 49 * 0.1, rel=1e-9)
    assert res.estimate.reacquisitions == before.reacquisitions + 1
    b_before, w_before = before.filter.mean[2], before.filter.mean[3]
    assert abs(res.estimate.filter.mean[2] - b_before) / b_before < 5e-3
    assert abs(res.estimate.filter.mean[3] - w_before) < 2 * np.sqrt(before.filter.cov[3, 3])
    assert res.estimate.filter.mean[0] == pytest.approx(sim.truth.position_rad[6649], abs=0.01)
    assert est.reacquisitions == 1  # only the very first sample of the uninterrupted run


@pytest.mark.parametrize(("t", "u", "y", "message", "field"), [
    ([0.0, 0.1], [4.0], [0.0, 0.0], "command_ma has 1 samples, t_s has 2", "command_ma"),
    ([0.0, 0.1], [4.0, 4.0], [0.0, float("nan")], "position_deg[1] must be finite", "position_deg"),
    ([0.0, 0.0], [4.0, 4.0], [0.0, 0.0], "t_s must be strictly increasing, t_s[1]=0.0 follows 0.0", "t_s"),
    ([], [], [], "at least one sample", "t_s"),
])
def test_bad_batches_raise_with_the_field_and_index(t, u, y, message, field):
    with pytest.raises(TelemetryError) as exc:
        ingest(P, T, initial_estimate(P, T), np.array(t), np.array(u), np.array(y))
    assert message in str(exc.value)
    assert exc.value.field == field


def test_batch_before_the_last_sample_is_refused(sim):
    tel = sim.telemetry
    est = ingest(P, T, initial_estimate(P, T), tel.t_s[:10], tel.command_ma[:10], tel.position_deg[:10]).estimate
    with pytest.raises(TelemetryError, match="not after the last accepted sample"):
        ingest(P, T, est, tel.t_s[5:15], tel.command_ma[5:15], tel.position_deg[5:15])


def test_prognosis_fields_and_status(sim):
    fit = fit_surrogate(P)
    empty = predict(P, T, fit, initial_estimate(P, T))
    assert empty.status == "no_data"
    est = run(initial_estimate(P, T), sim.telemetry, [])
    early = predict(P, T, fit, est)
    # 900 s in: the filter has converged, the trend's history (from 600 s after that) is short
    assert est.filter.converged and est.trend.n < 30
    assert early.status == "learning" and not early.converged and math.isfinite(early.rul_s.p50)
    assert early.motion_share == early.moving_fraction  # eq. 20 as in the paper while learning
    longer = simulate(Scenario("s", 2e-3, 0.0, 0.7, duration_s=2400.0), P, rng=np.random.default_rng(7))
    est = run(initial_estimate(P, T), longer.telemetry, [])
    assert est.trend.n >= 30
    d = predict(P, T, fit, est)
    assert d.status == "tracking" and d.converged
    for summary in (d.rul_s, d.rul_full_motion_s, d.eol_usage_s):
        assert summary.p05 <= summary.p50 <= summary.p95
    assert d.rul_s.p50 >= d.rul_full_motion_s.p50  # eq. 20 with f_m < 1
    assert d.eol_usage_s.p50 == pytest.approx(d.usage_time_s + d.rul_s.p50, rel=1e-9)
    assert 0.5 < d.moving_fraction.mean < 0.9
    # once usable, eq. 20 divides by the share the friction's growth shows: the growth record has
    # blocks by now, and the share is near the moving fraction on this steady-stroking valve
    assert est.growth.blocks >= 2 and est.growth.growth > 0
    share = d.motion_share
    assert share.p05 < share.mean < share.p95
    assert 0.7 < share.mean / d.moving_fraction.mean < 1.3
    assert d.rul_s.p50 == pytest.approx(d.rul_full_motion_s.p50 / np.exp(share.mu), rel=0.05)
    assert d.steady_speed_mean == pytest.approx(P.steady_speed(d.friction_mean), rel=1e-2)
    # no surrogate: Algorithm 1 directly gives the same answer
    direct = predict(P, T, None, est)
    assert direct.rul_s.p50 == pytest.approx(d.rul_s.p50, rel=1e-3)


def test_ingest_many_equals_ingest_of_each_valve():
    sims = [simulate(Scenario(f"m{i}", 1e-3 * (i + 1), 1e-5 * i, (1.0, 0.6, 0.4)[i]), P,
                     rng=np.random.default_rng(20 + i)) for i in range(3)]
    ests = [initial_estimate(P, T) for _ in sims]
    for k in range(0, 30_000, 10_000):  # 30,000 samples per round: the threaded path
        items = [(P, T, e, s.telemetry.t_s[k:k + 10_000], s.telemetry.command_ma[k:k + 10_000],
                  s.telemetry.position_deg[k:k + 10_000]) for e, s in zip(ests, sims)]
        with ThreadPoolExecutor(4) as executor:
            many = ingest_many(items, executor=executor)
        one = [ingest(*item) for item in items]
        for a, b in zip(many, one):
            assert_same(a.estimate, b.estimate)
            np.testing.assert_array_equal(a.omega_rad_s, b.omega_rad_s)
        ests = [r.estimate for r in many]
    with pytest.raises(TelemetryError, match="position_deg"):
        ingest_many([(P, T, ests[0], np.array([1e9]), np.array([4.0]), np.array([np.nan]))])


def test_ingest_and_predict_many_equals_ingest_then_predict():
    fit = fit_surrogate(P)
    sims = [simulate(Scenario(f"p{i}", 1e-3 * (i + 1), 0.0, (1.0, 0.6, 0.4, 0.8)[i]), P,
                     rng=np.random.default_rng(40 + i)) for i in range(4)]
    ests = [initial_estimate(P, T) for _ in sims]
    for k in (0, 6_000):  # 24,000 samples per round: the threaded path
        items = [(P, T, fit if i % 2 else None, e, s.telemetry.t_s[k:k + 6_000],
                  s.telemetry.command_ma[k:k + 6_000], s.telemetry.position_deg[k:k + 6_000])
                 for i, (e, s) in enumerate(zip(ests, sims))]
        with ThreadPoolExecutor(4) as executor:
            many = ingest_and_predict_many(items, executor=executor)
        for (result, prognosis), (p, tu, sur, e, t, u, y) in zip(many, items, strict=True):
            alone = ingest(p, tu, e, t, u, y)
            assert_same(result.estimate, alone.estimate)
            assert prognosis == predict(p, tu, sur, alone.estimate)
        ests = [r.estimate for r, _ in many]
    with pytest.raises(TelemetryError, match="t_s"):
        ingest_and_predict_many([(P, T, None, ests[0], np.array([1.0, 1.0]), np.array([4.0, 4.0]),
                                  np.array([0.0, 0.0]))])


def test_checked_items_give_what_validated_ones_give(sim):
    """``checked=True`` (arrays the caller validated) skips the scans, not any result."""
    tel = sim.telemetry
    fit = fit_surrogate(P, n_friction=6, n_wear=3)
    est = initial_estimate(P, T)
    for a, b in ((0, 3000), (3000, 6000), (6000, 9000)):
        item = (P, T, fit, est, tel.t_s[a:b], tel.command_ma[a:b], tel.position_deg[a:b])
        (checked, p1), = ingest_and_predict_many([item], checked=True)
        (plain, p2), = ingest_and_predict_many([item])
        assert checked.estimate.to_dict() == plain.estimate.to_dict() and p1 == p2
        est = plain.estimate
    # the start after the estimate's last sample and the lengths are still checked
    with pytest.raises(TelemetryError, match="not after"):
        ingest_and_predict_many([(P, T, None, est, tel.t_s[:2], tel.command_ma[:2], tel.position_deg[:2])],
                                checked=True)
    with pytest.raises(TelemetryError, match="samples"):
        ingest_and_predict_many([(P, T, None, initial_estimate(P, T), tel.t_s[:3], tel.command_ma[:2],
                                  tel.position_deg[:3])], checked=True)


@pytest.mark.slow
@pytest.mark.parametrize("period_s", [0.1, 0.5])
def test_motion_share_times_the_wear_rate_is_the_observed_growth_rate(period_s):
    """Oracle: friction-only wear, so d log b / dt = w_b omega^2 exactly in the simulator. The
    share times the trend's wear rate must give the valve's true log-friction growth per usage
    second over steady full-speed motion's: true growth over the integral of w_b omega_ss(b)^2."""
    scenario = Scenario("s", 2e-3, 0.0, 0.6, duration_s=4000.0, sample_period_s=period_s)
    sim = simulate(scenario, P, rng=np.random.default_rng(21))
    per_batch = int(round(60.0 / period_s))
    est = run(initial_estimate(P, T), sim.telemetry, list(range(per_batch, sim.telemetry.t_s.size, per_batch)))
    d = predict(P, T, fit_surrogate(P), est)
    assert d.converged
    truth = sim.truth
    t = sim.telemetry.t_s
    dt = np.diff(t, prepend=t[0])
    late = t >= t[-1] - 1200.0  # the share weighs recent usage most: compare the last 20 minutes
    lb = np.log(truth.lumped_friction)
    rate = (lb[late][-1] - lb[late][0]) / np.sum(P.steady_speed(truth.lumped_friction[late]) ** 2 * dt[late])
    w_trend = est.trend.rate_at(float(est.filter.mean[2]), est.trend.slope(P, T.trend_min_span))
    assert np.exp(d.motion_share.mu) * w_trend == pytest.approx(rate, rel=0.03)


def test_the_spread_of_the_share_takes_in_how_far_it_has_moved_lately():
    """The prediction leans to the share where the valve is now (``current_share``) as far as it is
    sure; how far it lies from the recency-weighted ratio of growth to exposure joins the spread."""
    from prognostics.usage import GrowthState, current_share, growth_share, update_growth

    longer = simulate(Scenario("s", 2e-3, 0.0, 0.7, duration_s=2400.0), P, rng=np.random.default_rng(7))
    est = run(initial_estimate(P, T), longer.telemetry, [])
    fit = fit_surrogate(P)
    # a growth record whose share rose from 0.5 to 0.74 (cumulative growth 0.5 x + 0.2 x^2)
    x = np.linspace(0.0, 0.6, 30_001)
    drifting = update_growth(GrowthState(), np.full(30_000, 0.1), np.diff(0.5 * x + 0.2 * x * x), np.diff(x))
    d = predict(P, T, fit, replace(est, growth=drifting))
    base = growth_share(drifting, d.moving_fraction, math.sqrt(est.filter.cov[2, 2]) / est.filter.mean[2])
    now = current_share(drifting, T.trend_min_span * math.log(P.eol_friction / P.friction), 1.0).share
    assert now == pytest.approx(0.74, rel=1e-6)
    # noise-free: the share now is certain, and the median is it
    assert d.motion_share.mu == pytest.approx(math.log(now), rel=1e-9)
    moved = math.log(now / (drifting.growth / drifting.exposure))  # against the recency-weighted ratio
    # (a tracking prognosis scales its spreads by interval_scale)
    assert d.motion_share.sigma == pytest.approx(T.interval_scale * math.hypot(base.sigma, moved), rel=1e-12)
    assert d.motion_share.sigma > T.interval_scale * (base.sigma + 0.01)
    # a steady share (0.6 all along) leaves the spread as it was
    steady = update_growth(GrowthState(), np.full(30_000, 0.1), np.diff(0.6 * x), np.diff(x))
    s = predict(P, T, fit, replace(est, growth=steady))
    base = growth_share(steady, s.moving_fraction, math.sqrt(est.filter.cov[2, 2]) / est.filter.mean[2])
    assert s.motion_share.sigma == pytest.approx(T.interval_scale * base.sigma, rel=1e-6)
    assert s.motion_share.mu == pytest.approx(math.log(0.6), abs=1e-6)


def test_the_friction_full_voltage_runs_give_moves_the_prediction():
    """A measured plateau friction 2% above the filter's starts the RUL integral there."""
    from prognostics.rul import trend_life_integral
    from prognostics.strokes import MIN_RUNS, StrokeState, _record_run

    longer = simulate(Scenario("s", 2e-3, 0.0, 0.7, duration_s=2400.0), P, rng=np.random.default_rng(7))
    est = run(initial_estimate(P, T), longer.telemetry, [])
    fit = fit_surrogate(P)
    plain = predict(P, T, fit, replace(est, strokes=StrokeState()))
    b = est.filter.mean[2]
    # runs over the last minute of usage, each 2% above the filter's friction, 0.01% apart
    acc = np.zeros(1 + len(StrokeState().lines))
    for u in np.linspace(est.usage_time_s - 60.0, est.usage_time_s, MIN_RUNS + 2):
        _record_run(acc, u, math.log(1.02 * b), 1e-8)
    measured = StrokeState(runs=int(acc[0]), lines=tuple(acc[1:]))
    shifted = predict(P, T, fit, replace(est, strokes=measured))
    w = est.trend.rate_at(b, plain.trend_slope)
    expected = (trend_life_integral(P, np.array([1.02 * b]), np.array([w]), plain.trend_slope)[0]
                / trend_life_integral(P, np.array([b]), np.array([w]), plain.trend_slope)[0])
    assert shifted.rul_full_motion_s.p50 / plain.rul_full_motion_s.p50 == pytest.approx(expected, rel=5e-3)
    assert expected < 0.97
    assert shifted.friction_mean == plain.friction_mean  # the filter's own friction is reported


def test_a_measured_share_leaves_only_the_slopes_error_in_the_rate():
    """The share is observed growth over the growth the filter's w_b gives, so the prediction
    depends on their product: with the share measured, the rate's variance for prediction is the
    slope's term alone (floored), not the line's level as well; b's row is untouched and the
    filter's correlation kept."""
    from prognostics.estimate import prediction_covariance, wear_memory_s
    from prognostics.rul import WearTrend

    longer = simulate(Scenario("s", 2e-3, 0.0, 0.7, duration_s=2400.0), P, rng=np.random.default_rng(7))
    est = run(initial_estimate(P, T), longer.telemetry, [])
    fs, tr = est.filter, est.trend
    # a history whose w_b rises along ln b and scatters about the line
    rng = np.random.default_rng(3)
    lb = np.linspace(math.log(P.friction), math.log(P.friction) + 0.4, 400)
    w = fs.wear_rate * (1.0 + 0.3 * (lb - lb[-1])) * (1.0 + 0.05 * rng.standard_normal(lb.size))
    tr = WearTrend().add(np.exp(lb), w, 0.0)
    tuning = replace(T, min_wear_rel_std=1e-6).resolve(P)
    slope = tr.slope(P, tuning.trend_min_span)
    assert slope > 0
    resid = tr.residual_wear_var(slope)
    independent = max(tr.n * tuning.trend_interval_s / wear_memory_s(fs, tuning), 1.0)
    reach = 0.5 * math.log(P.eol_friction / fs.mean[2]) / fs.wear_rate
    slope_term = tr.slope_var(resid, independent) * reach * reach
    level = resid / fs.wear_rate**2 / independent
    assert level > 100 * tuning.min_wear_rel_std**2 and slope_term > 100 * tuning.min_wear_rel_std**2
    apart = prediction_covariance(P, fs, tr, slope, tuning)
    joint = prediction_covariance(P, fs, tr, slope, tuning, share_measured=True)
    assert apart[1, 1] == pytest.approx(level + slope_term, rel=1e-9)
    assert joint[1, 1] == pytest.approx(tuning.min_wear_rel_std**2 + slope_term, rel=1e-12)
    assert joint[0, 0] == apart[0, 0]
    corr = lambda c: c[0, 1] / math.sqrt(c[0, 0] * c[1, 1])  # noqa: E731
    assert corr(joint) == pytest.approx(corr(fs.cov[2:4, 2:4]), rel=1e-9)
    # the floor still holds where the slope is certain
    floored = prediction_covariance(P, fs, tr, 0.0, replace(tuning, min_wear_rel_std=0.1), share_measured=True)
    assert floored[1, 1] == pytest.approx(0.1**2, rel=1e-12)  # narrowed from the filter's, never widened


def _finish_reference(work):
    """``prognostics.estimate._finish`` as it was, the trend's picks and the growth steps through
    np.diff of concatenated arrays: the oracle of the in-place forms."""
    from prognostics.estimate import IngestResult
    from prognostics.strokes import update_strokes
    from prognostics.ukf import FilterState
    from prognostics.usage import update_growth, update_usage
    params, tuning, estimate, fs = work.params, work.tuning, work.estimate, work.estimate.filter
    omega, b, log_w, pbb, pll, dt, moving_s = work.out
    log_rho, converged, repairs, reacq = work.kernel
    w = np.exp(log_w)
    pww = w * w * pll
    n = work.t.size
    cum_usage = estimate.usage.usage_s + np.cumsum(dt)
    usage = update_usage(estimate.usage, dt, moving_s, tuning.moving_block_s)
    converged_usage_s = estimate.converged_usage_s
    if converged and converged_usage_s is None:
        spread = np.sqrt(np.maximum(pll, 0.0))
        hit = np.flatnonzero(spread <= tuning.target_spread_initial)
        converged_usage_s = float(cum_usage[hit[0] if hit.size else n - 1])
    trend = estimate.trend
    growth = estimate.growth
    if converged:
        seg = np.flatnonzero(cum_usage >= converged_usage_s + tuning.trend_warmup_s)
        if seg.size:
            acc = trend.pending_s + np.cumsum(dt[seg])
            ticks = np.floor(acc / tuning.trend_interval_s)
            pick = seg[np.flatnonzero(np.diff(np.concatenate([[0.0], ticks])) > 0)]
            pending = float(acc[-1] - ticks[-1] * tuning.trend_interval_s)
            trend = trend.add(b[pick], w[pick], pending)
            log_b = np.log(np.maximum(b, 1e-300))
            step = np.diff(np.concatenate([[math.log(max(float(fs.mean[2]), 1e-300))], log_b]))
            speed = params.steady_speed(b[seg])
            growth = update_growth(growth, dt[seg], step[seg], w[seg] * speed * speed * dt[seg])
    strokes = update_strokes(estimate.strokes, params, work.u_prev, work.t, work.theta_d, work.y, cum_usage, dt)
    new = ValveEstimate(
        filter=FilterState(mean=work.x, cov=work.p, log_wear_noise=float(log_rho), converged=bool(converged),
                           repairs=fs.repairs + int(repairs)),
        usage=usage, growth=growth, trend=trend, strokes=strokes, forecasts=estimate.forecasts,
        growth_record=estimate.growth_record, last_t=float(work.t[-1]), last_command_ma=float(work.u[-1]),
        samples=estimate.samples + n, converged_usage_s=converged_usage_s,
        reacquisitions=estimate.reacquisitions + int(reacq))
    return IngestResult(estimate=new, omega_rad_s=omega, friction=b, wear_rate=w, friction_var=pbb,
                        wear_rate_var=pww, usage_dt_s=dt, usage_time_s=cum_usage)


def _bits(x):
    """A value's exact content: arrays by dtype, shape and bytes, floats by their hex form."""
    import dataclasses
    if dataclasses.is_dataclass(x):
        return type(x).__name__, [(f.name, _bits(getattr(x, f.name))) for f in dataclasses.fields(x)]
    if isinstance(x, np.ndarray):
        return "array", x.dtype.str, x.shape, x.tobytes()
    if isinstance(x, (tuple, list)):
        return type(x).__name__, [_bits(v) for v in x]
    if isinstance(x, float):
        return "float", x.hex()
    return type(x).__name__, repr(x)


_FINISH_TELEMETRY = {}


@settings(max_examples=12, deadline=None)
@given(cuts=st.lists(st.integers(1, 59_999), min_size=5, max_size=60), resistance=st.booleans())
def test_finish_equals_its_reference_bit_for_bit(cuts, resistance):
    """Across convergence, the trend's start and its ticks, on any batch split."""
    from prognostics.estimate import _filter, _finish, _prepare
    from prognostics.simulate import paper_scenarios
    if resistance not in _FINISH_TELEMETRY:
        scenario = paper_scenarios(P)["resistance" if resistance else "friction"]
        _FINISH_TELEMETRY[resistance] = simulate(replace(scenario, duration_s=6000.0), P,
                                                 rng=np.random.default_rng(11)).telemetry
    tel = _FINISH_TELEMETRY[resistance]
    est = initial_estimate(P, T)
    bounds = [0, *sorted(set(cuts)), tel.t_s.size]
    converged_seen = False
    for a, b in zip(bounds[:-1], bounds[1:]):
        work = _filter(_prepare(P, T, est, tel.t_s[a:b], tel.command_ma[a:b], tel.position_deg[a:b]))
        got = _finish(work)
        assert _bits(got) == _bits(_finish_reference(work))
        est = got.estimate
        converged_seen |= est.trend.n > 0
    assert converged_seen


def _set_variance_reference(cov: np.ndarray, i: int, var: float) -> None:
    """``_set_variance`` as it was for every shape: a row and a column scaled in place."""
    if cov[i, i] > 0:
        scale = math.sqrt(var / cov[i, i])
        cov[i, :] *= scale
        cov[:, i] *= scale
    else:
        cov[i, i] = var


@settings(max_examples=300, deadline=None)
@given(c=st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=4), i=st.integers(0, 1),
       var=st.floats(0.0, 1e6), zero_diagonal=st.booleans())
def test_set_variance_of_a_2x2_equals_its_reference_bit_for_bit(c, i, var, zero_diagonal):
    from prognostics.estimate import _set_variance
    cov = np.array([[abs(c[0]) + 1e-9, c[1]], [c[2], abs(c[3]) + 1e-9]])
    if zero_diagonal:
        cov[i, i] = 0.0
    got, ref = cov.copy(), cov.copy()
    _set_variance(got, i, var)
    _set_variance_reference(ref, i, var)
    assert got.tobytes() == ref.tobytes()
