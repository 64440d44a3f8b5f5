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
