"""RUL distribution: eq. 26 / Algorithm 1 mapping, eq. 20 correction, edge decisions, trend."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from prognostics import ValveParams, fit_surrogate
from prognostics.rul import (
    _SUMMARY_LEVELS,
    LOG_SERIES_REACH,
    WearTrend,
    _order_statistics,
    quasi_steady_life_integral,
    rul_distribution,
    standard_draws,
    trend_life_integral,
)
from prognostics.surrogate import simulate_to_eol
from prognostics.usage import FractionEstimate

P = ValveParams()
FIT = fit_surrogate(P)
CERTAIN_FULL = FractionEstimate(mean=1.0, p05=1.0, p95=1.0, a=1e9, b=1e-3)


def fraction(f, conc=1e7):
    return FractionEstimate(mean=f, p05=f, p95=f, a=f * conc, b=(1 - f) * conc)


def test_trend_integral_reduces_to_the_constant_rate_life():
    b = np.array([0.8, 1.0, 1.5])
    w = np.array([1e-3, 2e-3, 5e-4])
    np.testing.assert_allclose(trend_life_integral(P, b, w, 0.0), quasi_steady_life_integral(P, b) / w, rtol=1e-9)
    assert np.all(trend_life_integral(P, b, w, 1e-3) < quasi_steady_life_integral(P, b) / w)
    assert np.isinf(trend_life_integral(P, np.array([1.0]), np.array([1e-3]), -1e-2))[0]


def test_narrow_distribution_maps_to_direct_simulation_divided_by_f_m():
    mean = np.array([1.2, np.log(1e-3)])  # (b, log w_b), as the filter carries them
    cov = np.diag([1e-12, 1e-16])
    d = rul_distribution(P, FIT, mean, cov, fraction(0.5), usage_time_s=100.0)
    direct = simulate_to_eol(1.2, 1e-3, P.model_vector(), P.min_steady_speed, 1e12)
    assert d.rul_full_motion_s.p50 == pytest.approx(direct, rel=2e-3)
    assert d.rul_s.p50 == pytest.approx(direct / 0.5, rel=2e-3)  # eq. 20
    assert d.eol_usage_s.p50 == pytest.approx(100.0 + d.rul_s.p50)  # eq. 21
    assert d.in_domain_fraction == 1.0 and d.unbounded_fraction == 0.0


def test_spread_in_w_gives_skewed_percentiles_that_match_monte_carlo():
    mean = np.array([1.2, np.log(1e-3)])
    cov = np.diag([1e-6, 0.1**2])
    d = rul_distribution(P, FIT, mean, cov, fraction(1.0 - 1e-6), usage_time_s=0.0)
    rng = np.random.default_rng(9)
    w = np.exp(rng.normal(np.log(1e-3), 0.1, 200_000))
    b = rng.normal(1.2, 1e-3, 200_000)
    mc = quasi_steady_life_integral(P, b) / w
    assert d.rul_full_motion_s.p05 == pytest.approx(np.percentile(mc, 5), rel=0.02)
    assert d.rul_full_motion_s.p95 == pytest.approx(np.percentile(mc, 95), rel=0.02)
    assert d.rul_full_motion_s.p95 - d.rul_full_motion_s.p50 > d.rul_full_motion_s.p50 - d.rul_full_motion_s.p05


def test_every_wear_draw_wears_and_a_trend_that_stops_wear_is_capped_and_counted():
    # a spread of 200% in w_b: through its logarithm no draw is ever <= 0
    wide = rul_distribution(P, FIT, np.array([1.2, np.log(1e-4)]), np.diag([1e-8, 2.0**2]), fraction(0.9),
                            usage_time_s=0.0, rul_cap_s=1e12)
    assert wide.unbounded_fraction == 0.0 and wide.rul_s.p95 < 1e12
    # a falling rate reaches zero before EOL for the draws whose rate is below
    # -slope * ln(b_eol / b) = 2e-4 * ln(1.975 / 1.2) = 9.97e-5: P(log w < log 9.97e-5) = P(z < 0) ~ 0.5
    d = rul_distribution(P, FIT, np.array([1.2, np.log(1e-4)]), np.diag([1e-8, 1.0]), fraction(0.9),
                         usage_time_s=0.0, trend_slope=-2e-4, rul_cap_s=1e8)
    z = (np.log(-(-2e-4) * np.log(P.eol_friction / 1.2)) - np.log(1e-4)) / 1.0
    from scipy.stats import norm
    assert d.unbounded_fraction == pytest.approx(norm.cdf(z), abs=0.03)
    assert d.rul_s.p95 == 1e8


def test_past_threshold_is_zero_rul():
    d = rul_distribution(P, FIT, np.array([P.eol_friction * 1.05, np.log(1e-3)]), np.diag([1e-10, 1e-6]),
                         fraction(0.8), usage_time_s=5.0)
    assert d.rul_s.p95 == 0.0 and d.eol_usage_s.mean == 5.0


def test_outside_the_surrogate_domain_falls_back_to_algorithm1():
    w = 2.0 * FIT.domain.wear_max  # above the fitted domain
    d = rul_distribution(P, FIT, np.array([1.0, np.log(w)]), np.diag([1e-12, 1e-12]), fraction(1 - 1e-6), 0.0)
    assert d.in_domain_fraction == 0.0
    direct = simulate_to_eol(1.0, w, P.model_vector(), P.min_steady_speed, 1e12)
    assert d.rul_full_motion_s.p50 == pytest.approx(direct, rel=1e-3)


def test_uncertain_f_m_widens_the_corrected_rul():
    mean, cov = np.array([1.2, np.log(1e-3)]), np.diag([1e-10, 1e-8])
    sure = rul_distribution(P, FIT, mean, cov, fraction(0.5), 0.0)
    unsure = rul_distribution(P, FIT, mean, cov, fraction(0.5, conc=20.0), 0.0)
    assert unsure.rul_s.p95 - unsure.rul_s.p05 > 5 * (sure.rul_s.p95 - sure.rul_s.p05)


def test_trend_recovers_a_wear_law_linear_in_log_friction():
    b = np.linspace(1.0, 1.5, 200)
    w = 1e-3 + 2e-3 * np.log(b)
    trend = WearTrend().add(b, w, 0.0)
    assert trend.slope(P, 0.1) == pytest.approx(2e-3, rel=1e-6)
    flat = WearTrend().add(b, np.full_like(b, 1e-3) + 1e-5 * np.sin(b * 50), 0.0)
    assert abs(flat.slope(P, 0.1)) < 2e-5  # 1% of the sloped law's
    narrow = WearTrend().add(np.linspace(1.0, 1.01, 200), w[:200], 0.0)
    assert narrow.slope(P, 0.1) == 0.0  # too little of the life seen
    assert WearTrend.from_dict(trend.to_dict()) == trend


def test_a_falling_trend_follows_its_line():
    """w_b(b) = 2e-3 - 5e-4 ln b, a fall neither wear mode gives: the line's rate at any friction
    is the law's, and the prediction has no profile (it follows the line)."""
    b = np.linspace(1.0, 1.6, 300)
    trend = WearTrend().add(b, 2e-3 - 5e-4 * np.log(b), 0.0)
    slope = trend.slope(P, 0.1)
    assert slope == pytest.approx(-5e-4, rel=1e-9)
    for at in (1.0, 1.3, 1.9):
        assert trend.rate_at(at, slope) == pytest.approx(2e-3 - 5e-4 * np.log(at), rel=1e-9)
    assert trend.profile(1.6, slope, 0.5) is None
    assert trend.residual_wear_var(slope) == pytest.approx(0.0, abs=1e-18)
    assert WearTrend().add(b[:29], b[:29], 0.0).rate_at(1.0, 0.0) is None  # too few points


def test_a_steep_fall_is_bounded_by_half_the_mean_rate_and_the_wear_goes_on():
    """A short history whose scatter gives w_b(b) = 1e-3 - 8e-3 ln(b / 1.2), eight times the rate
    per unit ln b (a falling valve type's first trend): the slope used is -mw / 2 exactly, and
    every draw of the prediction reaches EOL where the raw line would have stopped most."""
    b = np.linspace(1.2, 1.25, 300)
    w = 1e-3 - 8e-3 * np.log(b / 1.2)
    trend = WearTrend().add(b, w, 0.0)
    slope = trend.slope(P, 0.05)
    assert slope == pytest.approx(-0.5 * np.mean(w), rel=1e-12)
    raw = np.polyfit(np.log(b), w, 1)[0]
    assert raw == pytest.approx(-8e-3, rel=1e-9)
    at = float(b[-1])
    cov = np.diag([1e-8, 0.05**2])
    mean_bw = np.array([at, np.log(trend.rate_at(at, slope))])
    bounded = rul_distribution(P, FIT, mean_bw, cov, fraction(0.9), usage_time_s=0.0, trend_slope=slope,
                               rul_cap_s=1e9)
    unbounded = rul_distribution(P, FIT, mean_bw, cov, fraction(0.9), usage_time_s=0.0, trend_slope=raw,
                                 rul_cap_s=1e9)
    assert bounded.unbounded_fraction == 0.0 and bounded.rul_s.mean < 1e9
    assert unbounded.unbounded_fraction == 1.0


def _both_modes_path(q0: float, x: np.ndarray) -> np.ndarray:
    """Oracle: the lumped rate (units of its start) along ln b from x[0] with friction wear the
    share q0 there, by RK4 on dv/dx = 2 w_b v / (w_b + v) (module docstring of prognostics.rul)."""
    wb, v = q0, np.empty_like(x)
    v[0] = 1.0 - q0
    f = lambda q: 2.0 * wb * q / (wb + q)  # noqa: E731
    for i in range(1, x.size):
        h, y = x[i] - x[i - 1], v[i - 1]
        k1 = f(y); k2 = f(y + h / 2 * k1); k3 = f(y + h / 2 * k2); k4 = f(y + h * k3)  # noqa: E702
        v[i] = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return wb + v


@pytest.mark.parametrize("q0, row", [(0.75, 0), (0.3, 1)])
def test_trend_recovers_the_path_both_wear_modes_give_from_noise_free_history(q0, row):
    """A noise-free history of a valve wearing both ways (friction wear q0 of the rate at first):
    one of the two splits the trend allows is the valve's own, and its profile ahead follows the
    true rate to EOL; the RUL along it matches direct integration of the true path."""
    from prognostics.rul import friction_wear_shares, profile_life_integral

    x = np.linspace(0.0, 1.2, 120_001)
    w = 1e-3 * _both_modes_path(q0, x)
    seen = x <= 0.3
    trend = WearTrend().add(np.exp(x[seen][::100]), w[seen][::100], 0.0)
    slope = trend.slope(P, 0.1)
    b_now = float(np.exp(x[seen][-1]))
    rate = trend.rate_at(b_now, slope)
    assert rate == pytest.approx(w[seen][-1], rel=5e-3)
    centroid = float(np.mean(x[seen][::100]))
    q_true = q0 * 1e-3 / np.interp(centroid, x, w)
    # the split at the history's centroid, from the line's mean rate there and its slope
    assert friction_wear_shares(float(np.mean(w[seen][::100])), slope)[row] == pytest.approx(q_true, abs=0.01)
    profile = trend.profile(b_now, slope, 0.9)
    ahead = x >= x[seen][-1]
    true_log_ratio = np.log(np.interp(x[seen][-1] + np.linspace(0.0, 0.9, 33), x, w) / rate)
    np.testing.assert_allclose(profile.log_ratio[row], true_log_ratio, atol=0.01)
    # the RUL along the valve's own split against the true path, to a friction 0.9 up in ln b
    params = ValveParams(friction=b_now, min_steady_speed=float(P.steady_speed(b_now * np.exp(0.9))))
    xs = x[ahead & (x <= x[seen][-1] + 0.9)]
    direct = np.trapezoid(1.0 / (np.interp(xs, x, w) * params.steady_speed(np.exp(xs)) ** 2), xs)
    life = profile_life_integral(params, np.array([b_now]), np.array([rate]), profile.log_ratio[row], profile.span)[0]
    assert life == pytest.approx(direct, rel=0.01)
    other = profile_life_integral(params, np.array([b_now]), np.array([rate]), profile.log_ratio[1 - row],
                                  profile.span)[0]
    assert abs(other / direct - 1.0) > abs(life / direct - 1.0)


def test_the_profile_table_integrates_like_the_path_itself():
    """The tabulated profile (33 points, its inverse linear between them) against the rate
    computed along the way: the lives agree to 2e-5."""
    from prognostics.rul import PROFILE_POINTS, _profile_table, _resistance_part

    q, span = 0.7, 0.9
    table = np.empty(PROFILE_POINTS)
    _profile_table(q, 0.0, span, 0.0, table)
    params = ValveParams(min_steady_speed=float(P.steady_speed(P.friction * np.exp(span))))
    xs = np.linspace(0.0, span, 200_001)
    exact = np.array([q + _resistance_part(q, d) for d in xs[::50]])
    direct = np.trapezoid(1.0 / (np.interp(xs, xs[::50], exact) * params.steady_speed(P.friction * np.exp(xs)) ** 2),
                          xs)
    from prognostics.rul import profile_life_integral
    life = profile_life_integral(params, np.array([P.friction]), np.array([1.0]), table, span)[0]
    assert life == pytest.approx(direct, rel=2e-5)


def test_slope_variance_is_the_least_squares_one():
    rng = np.random.default_rng(3)
    b = np.linspace(1.0, 1.6, 400)
    w = 1e-3 + 2e-3 * np.log(b) + rng.normal(0, 1e-4, b.size)
    trend = WearTrend().add(b, w, 0.0)
    slope = trend.slope(P, 0.1)
    coef, cov = np.polyfit(np.log(b), w, 1, cov="unscaled")
    resid = w - np.polyval(coef, np.log(b))
    assert slope == pytest.approx(coef[0], rel=1e-9)
    assert trend.residual_wear_var(slope) == pytest.approx(np.mean(resid**2), rel=1e-9)
    # with every point independent, the slope's variance is sigma^2 / (n var(ln b))
    assert trend.slope_var(np.mean(resid**2), b.size) == pytest.approx(np.mean(resid**2) * cov[0, 0], rel=1e-9)



def test_algorithm_1_survives_wear_rates_that_underflow_or_overflow():
    """Draws far in the tail of log w_b (reachable from extreme models through the API) made
    the step size divide by zero (w * omega^2 == 0) or never advance (it was inf)."""
    model = P.model_vector()
    assert simulate_to_eol(1.0, 5e-324, model, P.min_steady_speed, 1e9) == 1e9
    assert simulate_to_eol(1.0, 1e308, model, P.min_steady_speed, 1e9) < 1e-300
    assert simulate_to_eol(1.0, math.inf, model, P.min_steady_speed, 1e9) == 0.0


def test_trend_integral_against_direct_integration_of_the_log_friction_law():
    """Oracle: integrate db/dt = (w + slope ln(b'/b)) b' omega_ss(b')^2 by a fine Euler march in
    ln b and compare the time to EOL."""
    b0, w0, slope = 1.1, 1e-3, 4e-4
    x = np.linspace(np.log(b0), np.log(P.eol_friction), 400_001)
    bb = np.exp(x)
    rate = (w0 + slope * (x - x[0])) * P.steady_speed(bb) ** 2  # d ln b / dt
    direct = np.trapezoid(1.0 / rate, x)
    assert trend_life_integral(P, np.array([b0]), np.array([w0]), slope)[0] == pytest.approx(direct, rel=1e-6)


def test_a_trend_stored_against_friction_itself_starts_again():
    old = {"n": 40, "sum_b": 48.0, "sum_w": 0.04, "sum_bb": 57.7, "sum_bw": 0.048, "sum_ww": 4e-5, "pending_s": 3.0}
    assert WearTrend.from_dict(old) == WearTrend()


def test_alternate_draws_follow_the_two_wear_mode_paths():
    """A certain friction and rate with two paths ahead: half the draws reach EOL along each, so
    the RUL's p05 and p95 are the two paths' own lives (direct simulation scaled by the profile's
    life over the constant-rate one) and the mean lies halfway."""
    from prognostics.rul import RateProfile, profile_life_integral

    b0, w0 = 1.2, 1e-3
    x = np.linspace(0.0, 0.6, 33)
    rows = np.vstack([np.log(1.0 + 0.8 * x), np.log(1.0 + 0.2 * x)])
    profile = RateProfile(span=0.6, log_ratio=rows)
    d = rul_distribution(P, FIT, np.array([b0, np.log(w0)]), np.diag([1e-14, 1e-14]), CERTAIN_FULL, 0.0,
                         trend_slope=1e-4, profile=profile)
    direct = simulate_to_eol(b0, w0, P.model_vector(), P.min_steady_speed, 1e12)
    constant = quasi_steady_life_integral(P, np.array([b0]))[0] / w0
    lives = [direct * profile_life_integral(P, np.array([b0]), np.array([w0]), row, 0.6)[0] / constant
             for row in rows]
    assert lives[0] < lives[1] < direct
    assert d.rul_full_motion_s.p05 == pytest.approx(lives[0], rel=2e-3)
    assert d.rul_full_motion_s.p95 == pytest.approx(lives[1], rel=2e-3)
    assert d.rul_full_motion_s.mean == pytest.approx(0.5 * (lives[0] + lives[1]), rel=2e-3)


@settings(max_examples=150, deadline=None)
@given(b=st.floats(0.3, 2.4), log_w=st.floats(-12.0, -4.0), rel_b=st.floats(0.0, 0.3), sd_lw=st.floats(0.0, 1.5),
       corr=st.floats(-0.99, 0.99), f=st.floats(0.05, 0.95), slope_rel=st.floats(-0.6, 0.6),
       curve=st.floats(-0.5, 0.5), span=st.floats(0.01, 2.0))
def test_node_logs_from_the_series_give_the_lives_of_each_draw_taking_its_own(
        b, log_w, rel_b, sd_lw, corr, f, slope_rel, curve, span):
    """Along a line or a profile, the draws whose node logs come from the series about the mean
    friction's give every figure within 1e-9 of the draws each taking its own logs, and the same
    capped and in-domain counts; friction spreads up to 30% (most draws then outside the series'
    reach) and means past EOL included."""
    sb = rel_b * b
    cov = np.array([[sb * sb, corr * sb * sd_lw], [corr * sb * sd_lw, sd_lw * sd_lw]])
    w = math.exp(log_w)
    x = np.log(b) + np.linspace(-0.1, 0.1, 40)
    trend = WearTrend().add(np.exp(x), w + slope_rel * w * (x - x.mean()) * (1.0 + curve * (x - x.mean())), 0.0)
    slope = trend.slope(P, 0.0)
    kw = dict(trend_slope=slope, profile=trend.profile(b, slope, span), rul_cap_s=1e9)
    args = (P, FIT, np.array([b, log_w]), cov, fraction(f, conc=50.0), 100.0)
    series = rul_distribution(*args, **kw)
    own = rul_distribution(*args, **kw, series_reach=0.0)
    for name in ("rul_full_motion_s", "rul_s", "eol_usage_s"):
        got, want = getattr(series, name).as_dict(), getattr(own, name).as_dict()
        for key in want:
            assert got[key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), (name, key)
    assert (series.unbounded_fraction, series.in_domain_fraction) == (own.unbounded_fraction, own.in_domain_fraction)


def test_a_converged_friction_spread_lies_within_the_series_reach_and_keeps_its_lives():
    """At a converged valve's friction spread (0.3%, three times the prediction's floor
    min_friction_rel_std), every draw is within the series' reach, and the lives match the
    own-log ones to 1e-9."""
    b, w = 1.2, 1e-3
    cov = np.diag([(0.003 * b) ** 2, 0.05 ** 2])
    args = (P, FIT, np.array([b, math.log(w)]), cov, fraction(0.8), 0.0)
    series = rul_distribution(*args, trend_slope=-0.2 * w)
    own = rul_distribution(*args, trend_slope=-0.2 * w, series_reach=0.0)
    assert series.rul_s.mean == pytest.approx(own.rul_s.mean, rel=1e-9)
    z, _ = standard_draws()
    c_mean = P.eol_friction / b - 1.0
    widest = max(abs(P.eol_friction / (b + 0.003 * b * zi) - 1.0 - c_mean) for zi in z[:, 0]) / (1.0 + c_mean)
    assert widest <= LOG_SERIES_REACH


_DRAW_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                         st.sampled_from([0.0, -0.0, 1.0, 2.0, 1e9, math.inf]))


@settings(max_examples=200, deadline=None)
@given(st.lists(_DRAW_VALUES, min_size=1, max_size=1200))
def test_order_statistics_match_numpy_partition(values):
    """The summary's own selection puts exactly np.partition's values (bit for bit) at the
    percentile positions, ties, infinities, zeros and NaN included."""
    x = np.array(values, dtype=np.float64)
    n = x.size
    lo = np.floor(_SUMMARY_LEVELS * (n - 1)).astype(np.int64)
    ks = np.stack([lo, np.minimum(lo + 1, n - 1)], axis=1).ravel()
    got = _order_statistics(x, ks)
    want = _numba_partition(x, ks)  # what the summary used before it had its own selection
    assert got[ks].tobytes() == want[ks].tobytes()
    assert sorted(map(repr, got.tolist())) == sorted(map(repr, x.tolist()))  # a permutation of x


@njit
def _numba_partition(x, ks):
    return np.partition(x, ks)


def _rul_distribution_reference(params, surrogate, mean_bw, cov_bw, fraction, usage_time_s, *, trend_slope=0.0,
                                profile=None, rul_cap_s=1e9, draws=None, series_reach=LOG_SERIES_REACH):
    """``rul_distribution`` as it was before its surrogate arrays were cached and its summaries
    built from one tolist(): the oracle the faster one must equal bit for bit."""
    from prognostics.rul import (_FLAT_PROFILE, _GL_NODES, _GL_WEIGHTS, _SUMMARY_LEVELS, RulDistribution,
                                 Summary, _cholesky_2x2, _rul_draws, standard_draws)
    z, u = draws if draws is not None else standard_draws()
    chol = _cholesky_2x2(cov_bw)
    use = surrogate is not None and surrogate.success
    coef = np.asarray(surrogate.coefficients if use else (0.0, 0.0, 0.0), dtype=np.float64)
    d = surrogate.domain if use else None
    domain = np.array([d.friction_min, d.friction_max, d.wear_min, d.wear_max] if d else [0.0, -1.0, 0.0, -1.0])
    f_p, f_q = fraction.quantile_grid()
    stats = np.empty((2, 1 + _SUMMARY_LEVELS.size))
    inside, unbounded, speed_mean, speed_std = _rul_draws(
        float(mean_bw[0]), float(mean_bw[1]), np.ascontiguousarray(chol), z, u, f_p, f_q, coef, domain, use,
        params.model_vector(), params.min_steady_speed, params.eol_friction, float(trend_slope), profile is not None,
        profile.span if profile is not None else 1.0, np.exp(-profile.log_ratio) if profile is not None else _FLAT_PROFILE,
        float(rul_cap_s), _GL_NODES, _GL_WEIGHTS, _SUMMARY_LEVELS, stats, series_reach)
    full, corrected = (Summary(*map(float, row)) for row in stats)
    m = z.shape[0]
    return RulDistribution(
        rul_full_motion_s=full, rul_s=corrected,
        eol_usage_s=Summary(*(float(usage_time_s + v) for v in stats[1])),
        unbounded_fraction=unbounded / m, in_domain_fraction=inside / m if surrogate is not None else 0.0,
        steady_speed_mean=speed_mean, steady_speed_std=speed_std, trend_slope=float(trend_slope))


def _exactly(a, b) -> bool:
    """Equal field by field, NaN equal to NaN, and of the same types."""
    return type(a) is type(b) and repr(a) == repr(b)


FAILED_FIT = replace(FIT, success=False)


@settings(max_examples=150, deadline=None)
@given(b=st.floats(0.6, 1.9), log_w=st.floats(-12.0, -4.0), rel_b=st.floats(0.0, 0.2), sd_lw=st.floats(0.0, 1.5),
       corr=st.floats(-0.99, 0.99), f=st.floats(0.05, 0.95), usage=st.floats(0.0, 1e5),
       which=st.sampled_from(["fit", "none", "failed"]), slope_rel=st.floats(-0.4, 0.6),
       kind=st.sampled_from(["constant", "line", "profile", "lognormal"]))
def test_rul_distribution_equals_its_reference_bit_for_bit(b, log_w, rel_b, sd_lw, corr, f, usage, which,
                                                           slope_rel, kind):
    from prognostics.rul import WearTrend
    from prognostics.usage import lognormal_share
    surrogate = {"fit": FIT, "none": None, "failed": FAILED_FIT}[which]
    sb = rel_b * b
    cov = np.array([[sb * sb, corr * sb * sd_lw], [corr * sb * sd_lw, sd_lw * sd_lw]])
    mean = np.array([b, log_w])
    w = math.exp(log_w)
    share = lognormal_share(math.log(f), 0.2) if kind == "lognormal" else fraction(f, conc=50.0)
    slope, profile = 0.0, None
    if kind in ("line", "profile"):
        slope = slope_rel * w
    if kind == "profile" and slope > 0:
        # a trend of 40 points about ln b with this rate and slope
        x = np.log(b) + np.linspace(-0.1, 0.1, 40)
        trend = WearTrend().add(np.exp(x), w + slope * (x - x.mean()), 0.0)
        profile = trend.profile(b, trend.slope(P, 0.0), 1.0)
    kw = dict(trend_slope=slope, profile=profile, rul_cap_s=1e7,
              draws=None if which == "fit" else standard_draws(200, 3))
    got = rul_distribution(P, surrogate, mean, cov, share, usage, **kw)
    assert _exactly(got, _rul_distribution_reference(P, surrogate, mean, cov, share, usage, **kw))
    assert type(got.eol_usage_s.p50) is float and type(got.rul_s.mean) is float


def _trend_add_reference(trend: WearTrend, b: np.ndarray, w: np.ndarray, pending_s: float) -> WearTrend:
    """``WearTrend.add`` as it was, through ndarray.sum()."""
    x = np.log(b)
    return WearTrend(n=trend.n + int(x.size), sum_lb=trend.sum_lb + float(x.sum()),
                     sum_w=trend.sum_w + float(w.sum()), sum_lblb=trend.sum_lblb + float((x * x).sum()),
                     sum_lbw=trend.sum_lbw + float((x * w).sum()), sum_ww=trend.sum_ww + float((w * w).sum()),
                     pending_s=pending_s)


@settings(max_examples=200, deadline=None)
@given(batches=st.lists(st.lists(st.tuples(st.floats(0.5, 2.0), st.floats(1e-6, 1e-2)), max_size=40), max_size=8),
       span=st.floats(0.01, 2.0))
def test_trend_add_and_profile_equal_their_references_bit_for_bit(batches, span):
    trend = ref = WearTrend()
    for k, batch in enumerate(batches):
        b = np.array([p[0] for p in batch], dtype=np.float64)
        w = np.array([p[1] for p in batch], dtype=np.float64)
        trend = trend.add(b, w, 0.1 * k)
        ref = _trend_add_reference(ref, b, w, 0.1 * k)
        assert repr(trend) == repr(ref)
    b_now = 1.1
    slope = trend.slope(P, 0.0)
    rate = trend.rate_at(b_now, slope)
    given_rate, own = trend.profile(b_now, slope, span, rate=rate), trend.profile(b_now, slope, span)
    assert (given_rate is None) == (own is None)
    if own is not None:
        assert given_rate.span == own.span and given_rate.log_ratio.tobytes() == own.log_ratio.tobytes()
