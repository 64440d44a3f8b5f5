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
