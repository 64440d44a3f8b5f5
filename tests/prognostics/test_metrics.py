import numpy as np
import pytest

from prognostics import metrics


def test_relative_accuracy_and_alpha():
    true = np.array([100.0, 100.0, 50.0])
    pred = np.array([110.0, 70.0, 50.0])
    np.testing.assert_allclose(metrics.relative_accuracy(pred, true), [0.9, 0.7, 1.0])
    np.testing.assert_array_equal(metrics.within_alpha(pred, true, 0.25), [True, False, True])


def test_alpha_lambda_uses_only_the_window():
    t = np.array([0.0, 30.0, 50.0, 95.0])
    true = 100.0 - t
    pred = np.array([1e6, true[1], true[2] * 2, 1e6])
    assert metrics.alpha_lambda_fraction(t, pred, true, 100.0) == pytest.approx(0.5)


def test_convergence_time():
    t = np.arange(5.0)
    assert metrics.convergence_time(t, np.array([False, True, False, True, True])) == 3.0
    assert metrics.convergence_time(t, np.array([True] * 5)) == 0.0
    assert metrics.convergence_time(t, np.array([True, True, True, True, False])) == float("inf")


def test_coverage_and_width():
    lo, hi, truth = np.array([0.0, 5.0]), np.array([10.0, 6.0]), np.array([5.0, 10.0])
    assert metrics.interval_coverage(lo, hi, truth) == 0.5
    assert metrics.relative_width(lo, hi, truth) == pytest.approx(np.median([2.0, 0.1]))


def test_early_miss_counts_only_truths_below_the_lower_end():
    lo, truth = np.array([1.0, 1.0, 1.0, 1.0]), np.array([0.5, 1.0, 2.0, 0.999])
    assert metrics.early_miss(lo, truth) == 0.5  # on the lower end is inside


def test_the_scale_needed_is_half_where_every_interval_is_twice_its_error():
    mid = np.array([100.0, 200.0, 300.0, 400.0])
    lo, hi = mid - np.array([10.0, 20.0, 30.0, 40.0]), mid + np.array([20.0, 40.0, 60.0, 80.0])
    truth = np.array([95.0, 220.0, 285.0, 440.0])  # half of the half-width on each side
    assert metrics.interval_scale_needed(lo, mid, hi, truth) == pytest.approx(0.5, rel=1e-12)


def test_intervals_scaled_by_the_scale_needed_cover_the_level():
    rng = np.random.default_rng(5)
    mid = rng.uniform(100.0, 1000.0, 500)
    lo, hi = mid - rng.uniform(1.0, 50.0, 500), mid + rng.uniform(1.0, 50.0, 500)
    truth = mid + rng.normal(0.0, 20.0, 500)
    k = metrics.interval_scale_needed(lo, mid, hi, truth)
    each = np.where(truth >= mid, (truth - mid) / (hi - mid), (mid - truth) / (mid - lo))
    assert k == pytest.approx(float(np.quantile(each, 0.9)), rel=1e-12)
    scaled = (mid - (mid - lo) * k * (1 + 1e-12), mid + (hi - mid) * k * (1 + 1e-12))
    assert metrics.interval_coverage(*scaled, truth) >= 0.9
    narrower = (mid - (mid - lo) * k * 0.99, mid + (hi - mid) * k * 0.99)
    assert metrics.interval_coverage(*narrower, truth) < 0.9


def test_a_zero_width_interval_off_the_truth_needs_an_infinite_scale():
    one = np.array([1.0])
    assert metrics.interval_scale_needed(one, one, one, np.array([2.0]), level=1.0) == np.inf
    assert metrics.interval_scale_needed(one, one, one, one, level=1.0) == 0.0


def test_white_noise_holds_about_as_many_independent_errors_as_it_has_samples():
    e = np.random.default_rng(0).standard_normal(20_000)
    assert metrics.independent_errors(e) == pytest.approx(20_000, rel=0.05)


def test_an_ar1_sequence_holds_the_textbook_number_of_independent_errors():
    """n (1 - phi) / (1 + phi) for an AR(1) sequence with coefficient phi."""
    rng = np.random.default_rng(1)
    phi, n = 0.8, 40_000
    e = np.empty(n)
    e[0] = rng.standard_normal()
    for i in range(1, n):
        e[i] = phi * e[i - 1] + rng.standard_normal()
    assert metrics.independent_errors(e) == pytest.approx(n * (1 - phi) / (1 + phi), rel=0.15)


def test_a_constant_or_short_sequence():
    assert metrics.independent_errors(np.full(10, 3.0)) == 1.0
    assert metrics.independent_errors(np.array([1.0, 2.0])) == 2.0


def test_with_independent_errors_the_band_share_is_the_binomial_one():
    """n independent calibrated errors cover Binomial(n, 0.9) / n of a life: the share of lives
    inside 85-95% is that distribution's mass there."""
    from scipy import stats
    n = 60
    e = np.tile([1.0, -1.0], n // 2)  # negative at lag 1: no correlation kept
    share = metrics.calibrated_band_share(e, draws=4000, seed=3)
    p = 2 * stats.norm.sf(metrics.Z90)
    k = np.arange(n + 1)
    inside = (k / n >= 0.85) & (k / n <= 0.95)
    expected = float(stats.binom.pmf(k[inside], n, 1 - p).sum())
    assert share == pytest.approx(expected, abs=0.03)


def test_persistent_errors_leave_few_lives_inside_the_band():
    rng = np.random.default_rng(4)
    e = np.empty(200)
    e[0] = 0.0
    for i in range(1, 200):
        e[i] = 0.97 * e[i - 1] + rng.standard_normal()
    assert metrics.independent_errors(e) < 10
    assert metrics.calibrated_band_share(e) < 0.6
    assert metrics.calibrated_band_share(rng.standard_normal(2000)) > 0.99


def test_scale_from_lives_is_the_median_lives_scale_on_the_footing_of_scale_one():
    """A life served at scale 2 whose truths lay 0.1..1.0 of its half-widths off needed, at scale
    1, 2 x their 95% quantile; the model's scale is the median over its lives."""
    tenths = np.arange(1, 11) / 10.0
    assert metrics.scale_from_lives([(2.0, tenths)]) == pytest.approx(2.0 * (0.9 + 0.55 * 0.1), rel=1e-12)
    assert metrics.scale_from_lives([(1.0, tenths)], level=0.9) == pytest.approx(0.91, rel=1e-12)
    two = metrics.scale_from_lives([(2.0, tenths), (1.0, tenths / 2.0)])
    assert two == pytest.approx((2.0 * 0.955 + 0.955 / 2.0) / 2.0, rel=1e-12)
    # one scale per prediction: a life whose setting changed half-way
    mixed = metrics.scale_from_lives([(np.array([1.0] * 5 + [2.0] * 5), tenths)])
    assert mixed == pytest.approx(float(np.quantile(tenths * np.array([1.0] * 5 + [2.0] * 5), 0.95)), rel=1e-12)
    assert metrics.LIVES_COVERAGE == metrics.COVERAGE_BAND[1]


def test_one_life_all_off_moves_the_scale_by_one_place_only():
    like = [(1.0, np.arange(1, 11) / 10.0 * f) for f in (0.9, 1.0, 1.1, 1.2)]
    off = (1.0, np.full(10, 25.0))  # a valve of another type under the model: every prediction 25 half-widths off
    assert metrics.scale_from_lives(like + [off]) == pytest.approx(1.1 * 0.955, rel=1e-12)  # the median of five
    assert metrics.scale_from_lives(like) == pytest.approx(1.05 * 0.955, rel=1e-12)


def test_scale_from_lives_needs_bounded_predictions():
    assert metrics.scale_from_lives([]) is None
    assert metrics.scale_from_lives([(1.0, np.array([]))]) is None
    assert metrics.scale_from_lives([(1.0, np.array([0.5] * 5 + [np.inf] * 5))]) is None  # unbounded medians
    assert metrics.scale_from_lives([(1.0, np.zeros(4))]) is None  # every truth on the median: no scale > 0


def test_intervals_scaled_from_earlier_lives_cover_a_like_life_at_the_level():
    """Lives whose errors come from one distribution: the scale the first ones set makes 95% of a
    long later life's intervals hold the truth (to sampling error)."""
    rng = np.random.default_rng(11)
    earlier = [(s, np.abs(rng.normal(0.0, 0.4 / s, 4000))) for s in (1.0, 0.5)]
    scale = metrics.scale_from_lives(earlier)
    later = np.abs(rng.normal(0.0, 0.4 / scale, 20_000))  # its ratios at that scale
    assert float(np.mean(later <= 1.0)) == pytest.approx(0.95, abs=0.005)
