"""Moving fraction: running sums and blocks against direct computation; the posterior."""

import math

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


# --- oracles: the faster forms against the ones they replaced -----------------------------------

def _current_share_reference(state: GrowthState, min_growth: float, independent_s: float):
    """``current_share`` as it was, with both right-hand sides through np.column_stack."""
    from prognostics.usage import ShareNow
    n = state.fit_n
    if n < 10 or state.total_growth < min_growth:
        return None
    a = np.array([[n, state.fit_x, state.fit_xx], [state.fit_x, state.fit_xx, state.fit_x3],
                  [state.fit_xx, state.fit_x3, state.fit_x4]])
    rhs = np.array([state.fit_y, state.fit_xy, state.fit_xxy])
    g = np.array([0.0, 1.0, 2.0 * state.total_exposure])
    try:
        solved = np.linalg.solve(a, np.column_stack((rhs, g)))
    except np.linalg.LinAlgError:
        return None
    c = solved[:, 0]
    spread = float(g @ solved[:, 1])
    share = float(c[1] + 2.0 * c[2] * state.total_exposure)
    if not (share > 0.0 and math.isfinite(share)):
        return None
    resid_var = max(state.fit_yy - float(c @ rhs), 0.0) / max(n - 3, 1)
    independent = max(state.usage_s / max(independent_s, 1e-9), 3.0)
    return ShareNow(share=share, log_var=resid_var * spread * n / independent / (share * share))


def _close_blocks_reference(cum_u, cum_num, cum_den, block_s, blocks, mean, m2):
    """``_close_blocks`` as it was, in numpy: np.searchsorted for each block's end."""
    start_u = start_n = start_d = 0.0
    edge = block_s - 1e-6
    while cum_u.size and cum_u[-1] - start_u >= edge:
        idx = int(np.searchsorted(cum_u - start_u, edge))
        den = cum_den[idx] - start_d
        if den > 0.0:
            ratio = (cum_num[idx] - start_n) / den
            blocks += 1
            delta = ratio - mean
            mean += delta / blocks
            m2 += delta * (ratio - mean)
        start_u, start_n, start_d = cum_u[idx], cum_num[idx], cum_den[idx]
    return blocks, mean, m2, start_u, start_n, start_d


@settings(max_examples=300, deadline=None)
@given(n=st.integers(0, 400), gap=st.floats(0.0, 0.6), seed=st.integers(0, 10_000), block_s=st.floats(0.05, 60.0),
       start=st.floats(0.0, 60.0), blocks=st.integers(0, 50), mean=st.floats(-1.0, 1.0), m2=st.floats(0.0, 5.0))
def test_close_blocks_equals_its_numpy_reference_bit_for_bit(n, gap, seed, block_s, start, blocks, mean, m2):
    """The compiled scan closes the same blocks at the same samples as the searchsorted form,
    with sample times that land exactly on block edges, zero-time samples and zero denominators."""
    from prognostics.usage import _close_blocks
    rng = np.random.default_rng(seed)
    dt = np.where(rng.uniform(size=n) < gap, 0.0, rng.choice([0.05, 0.1, 0.5, rng.uniform(0.01, 1.0)], size=n))
    cum_u = start + np.cumsum(dt)
    cum_num = np.cumsum(rng.uniform(0.0, 1.0, size=n) * dt)
    cum_den = np.cumsum(np.where(rng.uniform(size=n) < 0.2, 0.0, dt))
    got = _close_blocks(cum_u, cum_num, cum_den, block_s, blocks, mean, m2)
    want = _close_blocks_reference(cum_u, cum_num, cum_den, block_s, blocks, mean, m2)
    assert got[0] == want[0] and type(got[0]) is int
    assert [float(v).hex() for v in got[1:]] == [float(v).hex() for v in want[1:]]


def _update_growth_reference(state: GrowthState, dt_usage_s, growth, exposure) -> GrowthState:
    """``update_growth`` as it was, each sum turned into a Python float one by one."""
    from prognostics.usage import _growth_pass
    dt = np.asarray(dt_usage_s, dtype=np.float64)
    g = np.asarray(growth, dtype=np.float64)
    e = np.asarray(exposure, dtype=np.float64)
    used = state.usage_s + float(dt.sum())
    if not dt.size or used <= 0.0:
        return state
    sums = np.empty(13)
    run_u, run_g, run_e = _growth_pass(np.ascontiguousarray(dt), np.ascontiguousarray(g), np.ascontiguousarray(e),
                                       state.usage_s, used, state.total_exposure, state.total_growth,
                                       RECENCY_POWER, sums)
    cum_u = state.block_usage_s + run_u
    cum_g = state.block_growth + run_g
    cum_e = state.block_exposure + run_e
    blocks, mean, m2, su, sg, se = _close_blocks_reference(cum_u, cum_g, cum_e, GROWTH_BLOCK_S, state.blocks,
                                                           state.block_mean, state.block_m2)
    keep = (state.usage_s / used) ** RECENCY_POWER
    wg, we, sum_g, sum_e, n, sx, sxx, sx3, sx4, sy, sxy, sxxy, syy = (float(v) for v in sums)
    return GrowthState(growth=state.growth * keep + wg, exposure=state.exposure * keep + we,
                       usage_s=used, total_exposure=state.total_exposure + sum_e,
                       block_usage_s=float(cum_u[-1] - su), block_growth=float(cum_g[-1] - sg),
                       block_exposure=float(cum_e[-1] - se), blocks=blocks, block_mean=float(mean),
                       block_m2=float(m2), total_growth=state.total_growth + sum_g, fit_n=state.fit_n + int(n),
                       fit_x=state.fit_x + sx, fit_xx=state.fit_xx + sxx, fit_x3=state.fit_x3 + sx3,
                       fit_x4=state.fit_x4 + sx4, fit_y=state.fit_y + sy, fit_xy=state.fit_xy + sxy,
                       fit_xxy=state.fit_xxy + sxxy, fit_yy=state.fit_yy + syy)


def _same(a, b) -> bool:
    """Equal field by field (NaN equal to NaN) and of the same types."""
    return type(a) is type(b) and repr(a) == repr(b)


@settings(max_examples=100, deadline=None)
@given(n=st.integers(1, 3000), batches=st.integers(1, 6), c1=st.floats(0.1, 2.0), c2=st.floats(-0.5, 0.5),
       noise=st.floats(0.0, 1e-3), gap=st.floats(0.0, 0.3), seed=st.integers(0, 1000),
       min_growth=st.floats(0.0, 0.05), independent_s=st.floats(1e-3, 600.0))
def test_growth_update_and_current_share_equal_their_references_bit_for_bit(n, batches, c1, c2, noise, gap, seed,
                                                                           min_growth, independent_s):
    rng = np.random.default_rng(seed)
    state = ref = GrowthState()
    for _ in range(batches):
        dt = np.where(rng.uniform(size=n) < gap, 0.0, 0.1)
        e = rng.uniform(0.0, 2e-4, size=n)
        g = (c1 + 2 * c2 * (state.total_exposure + np.cumsum(e))) * e + rng.normal(0.0, noise, n)
        state = update_growth(state, dt, g, e)
        ref = _update_growth_reference(ref, dt, g, e)
        assert _same(state, ref)
        assert _same(current_share(state, min_growth, independent_s),
                     _current_share_reference(ref, min_growth, independent_s))


def _update_usage_reference(state: UsageState, dt_usage_s, moving_s, block_s: float) -> UsageState:
    """``update_usage`` as it was, through np.cumsum and ndarray.sum()."""
    dt = np.asarray(dt_usage_s, dtype=np.float64)
    mv = np.asarray(moving_s, dtype=np.float64)
    cum_u = state.block_usage_s + np.cumsum(dt)
    cum_m = state.block_moving_s + np.cumsum(mv)
    blocks, mean, m2, start_u, start_m, _ = _close_blocks_reference(cum_u, cum_m, cum_u, block_s, state.blocks,
                                                                    state.block_mean, state.block_m2)
    rest_u = (cum_u[-1] - start_u) if cum_u.size else state.block_usage_s
    rest_m = (cum_m[-1] - start_m) if cum_m.size else state.block_moving_s
    return UsageState(usage_s=state.usage_s + float(dt.sum()), moving_s=state.moving_s + float(mv.sum()),
                      block_usage_s=float(rest_u), block_moving_s=float(rest_m), blocks=blocks,
                      block_mean=float(mean), block_m2=float(m2))


@settings(max_examples=100, deadline=None)
@given(sizes=st.lists(st.integers(0, 2000), min_size=1, max_size=8), gap=st.floats(0.0, 0.5),
       seed=st.integers(0, 1000), block_s=st.floats(5.0, 300.0))
def test_update_usage_equals_its_reference_bit_for_bit(sizes, gap, seed, block_s):
    rng = np.random.default_rng(seed)
    state = ref = UsageState()
    for n in sizes:
        dt = np.where(rng.uniform(size=n) < gap, 0.0, rng.uniform(0.05, 0.5, size=n))
        mv = dt * rng.uniform(size=n)
        state = update_usage(state, dt, mv, block_s)
        ref = _update_usage_reference(ref, dt, mv, block_s)
        assert repr(state) == repr(ref)


@settings(max_examples=100, deadline=None)
@given(n=st.integers(1, 300), seed=st.integers(0, 10_000), usage0=st.floats(0.0, 1e5), power=st.sampled_from([2.0, 1.5]))
def test_growth_pass_recency_sums_equal_the_power_law_summed_in_python(n, seed, usage0, power):
    """The recency weights (u / U)^power of ``_growth_pass`` (a product for the default power 2,
    pow otherwise) sum to the Python sums of the same weights within 1e-14."""
    from prognostics.usage import _growth_pass
    rng = np.random.default_rng(seed)
    dt = np.where(rng.uniform(size=n) < 0.2, 0.0, 0.1)
    g, e = rng.uniform(0.0, 1e-4, n), rng.uniform(0.0, 2e-4, n)
    used = usage0 + float(dt.sum())
    if used <= 0.0:
        return
    out = np.empty(13)
    _growth_pass(dt, g, e, usage0, used, 0.0, 0.0, power, out)
    cu, wg, we = 0.0, 0.0, 0.0
    for i in range(n):
        cu += dt[i]
        gi, ei = (0.0, 0.0) if usage0 <= 0.0 and cu <= 0.0 else (g[i], e[i])
        weight = ((usage0 + cu) / used) ** power
        wg += gi * weight
        we += ei * weight
    assert out[0] == pytest.approx(wg, rel=1e-14, abs=0.0)
    assert out[1] == pytest.approx(we, rel=1e-14, abs=0.0)
