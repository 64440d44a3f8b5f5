"""Moving fraction: running sums and blocks against direct computation; the posterior."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics.usage import UsageState, moving_fraction, update_usage


def test_fraction_and_blocks_match_direct_computation():
    rng = np.random.default_rng(1)
    dt = np.full(20_000, 0.1)
    moving = rng.uniform(size=dt.size) < 0.7
    st_ = update_usage(UsageState(), dt, np.where(moving, dt, 0.0), block_s=100.0)
    assert st_.usage_s == pytest.approx(2000.0)
    assert st_.moving_s == pytest.approx(0.1 * moving.sum())
    per_block = moving.reshape(20, 1000).mean(axis=1)
    assert st_.blocks == 20
    assert st_.block_mean == pytest.approx(per_block.mean(), rel=1e-9)
    assert st_.block_m2 / (st_.blocks - 1) == pytest.approx(per_block.var(ddof=1), rel=1e-6)


@settings(max_examples=30, deadline=None)
@given(cuts=st.lists(st.integers(1, 4999), max_size=12), seed=st.integers(0, 1000))
def test_update_in_pieces_equals_one_update(cuts, seed):
    rng = np.random.default_rng(seed)
    dt = rng.choice([0.0, 0.1, 0.1, 0.1, 0.25], size=5000)
    moving = rng.uniform(size=dt.size) < 0.4
    moving_s = np.where(moving, dt, 0.0)
    whole = update_usage(UsageState(), dt, moving_s, block_s=60.0)
    piecewise = UsageState()
    for a, b in zip([0, *sorted(set(cuts))], [*sorted(set(cuts)), 5000]):
        piecewise = update_usage(piecewise, dt[a:b], moving_s[a:b], block_s=60.0)
    for field in ("usage_s", "moving_s", "block_usage_s", "block_moving_s", "block_mean", "block_m2"):
        assert getattr(piecewise, field) == pytest.approx(getattr(whole, field), rel=1e-9, abs=1e-9)
    assert piecewise.blocks == whole.blocks


def test_posterior_narrows_with_usage_and_brackets_the_estimate():
    rng = np.random.default_rng(2)
    short = update_usage(UsageState(), np.full(600, 0.1), 0.1 * (rng.uniform(size=600) < 0.5), 600.0)
    long = update_usage(UsageState(), np.full(200_000, 0.1), 0.1 * (rng.uniform(size=200_000) < 0.5), 600.0)
    fs, fl = moving_fraction(short, 600.0), moving_fraction(long, 600.0)
    for f in (fs, fl):
        assert f.p05 < f.mean < f.p95
    assert fl.p95 - fl.p05 < fs.p95 - fs.p05
    assert fl.mean == pytest.approx(0.5, abs=0.01)
    prior = moving_fraction(UsageState(), 600.0)
    assert prior.mean == pytest.approx(0.5) and prior.p05 == pytest.approx(0.05)


def test_state_round_trips_through_a_dict():
    s = update_usage(UsageState(), np.full(7000, 0.1), 0.1 * (np.arange(7000) % 3 == 0), 60.0)
    assert UsageState.from_dict(s.to_dict()) == s


# --- growth share -----------------------------------------------------------------------------

from prognostics.usage import (  # noqa: E402
    GROWTH_BLOCK_S,
    RECENCY_POWER,
    SHARE_PRIOR_LOG_STD,
    FractionEstimate,
    GrowthState,
    growth_share,
    current_share,
    update_growth,
)

PRIOR = FractionEstimate(mean=0.6, p05=0.5, p95=0.7, a=60.0, b=40.0)


def _samples(n: int, ratio, seed: int = 0):
    rng = np.random.default_rng(seed)
    dt = np.full(n, 0.1)
    exposure = rng.uniform(0.0, 2e-5, size=n)  # steady full-speed growth of log b per sample
    return dt, np.asarray(ratio) * exposure, exposure


def test_growth_share_is_the_prior_before_any_growth():
    share = growth_share(GrowthState(), PRIOR, friction_log_std=0.001)
    assert share.mu == pytest.approx(np.log(0.6))
    assert share.sigma == pytest.approx(SHARE_PRIOR_LOG_STD)
    assert share.p05 < np.exp(share.mu) < share.p95


def test_growth_share_recovers_a_known_share_and_may_exceed_one():
    for true in (0.35, 1.3):
        dt, g, e = _samples(200_000, true)
        state = update_growth(GrowthState(), dt, g, e)
        share = growth_share(state, PRIOR, friction_log_std=1e-4)
        assert np.exp(share.mu) == pytest.approx(true, rel=2e-3)
        assert share.sigma < 0.01
        assert state.blocks == int(200_000 * 0.1 // GROWTH_BLOCK_S)


def test_growth_share_weighs_recent_growth_more():
    n = 100_000
    ratio = np.where(np.arange(n) < n // 2, 0.5, 0.8)
    dt, g, e = _samples(n, ratio, seed=3)
    state = update_growth(GrowthState(), dt, g, e)
    # the weighted ratio, computed directly: weights (u / U)^RECENCY_POWER
    u = np.cumsum(dt)
    w = (u / u[-1]) ** RECENCY_POWER
    assert state.growth / state.exposure == pytest.approx((w @ g) / (w @ e), rel=1e-9)
    assert state.growth / state.exposure > 0.5 * (0.5 + 0.8) + 0.05  # nearer the recent 0.8


@settings(max_examples=30, deadline=None)
@given(cuts=st.lists(st.integers(1, 19_999), max_size=12), seed=st.integers(0, 1000))
def test_growth_in_pieces_equals_one_update(cuts, seed):
    dt, g, e = _samples(20_000, 0.7, seed=seed)
    dt[np.random.default_rng(seed).uniform(size=dt.size) < 0.05] = 0.0  # gaps are not usage
    whole = update_growth(GrowthState(), dt, g, e)
    piecewise = GrowthState()
    for a, b in zip([0, *sorted(set(cuts))], [*sorted(set(cuts)), 20_000]):
        piecewise = update_growth(piecewise, dt[a:b], g[a:b], e[a:b])
    for name in GrowthState.__slots__:
        assert getattr(piecewise, name) == pytest.approx(getattr(whole, name), rel=1e-9, abs=1e-15), name


def test_growth_state_round_trips_through_a_dict():
    dt, g, e = _samples(30_000, 0.9)
    s = update_growth(GrowthState(), dt, g, e)
    assert GrowthState.from_dict(s.to_dict()) == s


def _curve(n: int, c1: float, c2: float):
    """Samples whose cumulative growth y follows c1 x + c2 x^2 of the cumulative exposure x."""
    dt = np.full(n, 0.1)
    x = np.linspace(0.0, 0.6, n + 1)
    y = c1 * x + c2 * x * x
    return dt, np.diff(y), np.diff(x)


def test_current_share_recovers_the_share_now_on_a_known_curve():
    c1, c2 = 0.8, 0.15
    dt, g, e = _curve(40_000, c1, c2)
    state = update_growth(GrowthState(), dt, g, e)
    # the share at the end of the record, not the record's average (0.89 here)
    now = current_share(state, min_growth=0.05, independent_s=60.0)
    assert now.share == pytest.approx(c1 + 2 * c2 * 0.6, rel=1e-6)
    assert now.log_var == pytest.approx(0.0, abs=1e-12)  # noise-free: no scatter
    assert np.exp(growth_share(state, PRIOR, friction_log_std=1e-4).mu) < c1 + 2 * c2 * 0.6 - 0.01


def test_current_share_of_a_constant_share_waits_for_growth():
    dt, g, e = _curve(40_000, 0.7, 0.0)
    state = update_growth(GrowthState(), dt, g, e)
    assert current_share(state, min_growth=0.05, independent_s=60.0).share == pytest.approx(0.7, rel=1e-6)
    # growth of log b so far is 0.42: below a required 0.5 there is no share yet
    assert current_share(state, min_growth=0.5, independent_s=60.0) is None
    assert current_share(GrowthState(), min_growth=0.0, independent_s=60.0) is None


def test_current_share_variance_is_the_least_squares_one():
    """Noisy growth about a known curve, every point independent: the variance of the fitted
    slope at the end is numpy's least-squares one."""
    rng = np.random.default_rng(5)
    n = 5_000
    x = np.linspace(0.0, 0.6, n + 1)
    y = 0.8 * x + 0.15 * x * x
    y[1:] += rng.normal(0.0, 1e-3, n)
    state = update_growth(GrowthState(), np.full(n, 0.1), np.diff(y), np.diff(x))
    now = current_share(state, min_growth=0.05, independent_s=0.1)  # one independent point per sample
    coef, cov = np.polyfit(x[1:], y[1:], 2, cov=True)
    g = np.array([2 * 0.6, 1.0, 0.0])  # d/dx of (c2 x^2 + c1 x + c0) at x = 0.6
    slope = float(g @ coef)
    assert now.share == pytest.approx(slope, rel=1e-9)
    # polyfit scales by sse / (n - 3); the state counts each point as independent here
    assert now.log_var * slope**2 == pytest.approx(float(g @ cov @ g), rel=1e-6)
