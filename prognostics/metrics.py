"""Prognostics metrics (Saxena et al.): relative accuracy, alpha-lambda, convergence time,
interval coverage and width. Arrays are aligned per prediction, shape (n,).
"""

from __future__ import annotations

import numpy as np


def relative_accuracy(rul_pred: np.ndarray, rul_true: np.ndarray) -> np.ndarray:
    """1 - |true - predicted| / true for each prediction (true RUL > 0)."""
    rul_true = np.asarray(rul_true, dtype=np.float64)
    return 1.0 - np.abs(rul_true - np.asarray(rul_pred, dtype=np.float64)) / rul_true


def within_alpha(rul_pred: np.ndarray, rul_true: np.ndarray, alpha: float) -> np.ndarray:
    """Whether each prediction lies within alpha * true RUL of the true RUL (the alpha cone)."""
    return np.abs(np.asarray(rul_pred) - np.asarray(rul_true)) <= alpha * np.asarray(rul_true)


def lambda_window(t_pred: np.ndarray, eol_true: float, start: float, end: float) -> np.ndarray:
    """Mask of predictions made between ``start`` and ``end`` fractions of the true EOL."""
    t_pred = np.asarray(t_pred)
    return (t_pred >= start * eol_true) & (t_pred <= end * eol_true)


def alpha_lambda_fraction(t_pred: np.ndarray, rul_pred: np.ndarray, rul_true: np.ndarray, eol_true: float,
                          alpha: float = 0.25, start: float = 0.25, end: float = 0.9) -> float:
    """Fraction of the predictions inside the lambda window that are within alpha."""
    mask = lambda_window(t_pred, eol_true, start, end)
    if not mask.any():
        return float("nan")
    return float(np.mean(within_alpha(np.asarray(rul_pred)[mask], np.asarray(rul_true)[mask], alpha)))


def convergence_time(t_pred: np.ndarray, ok: np.ndarray) -> float:
    """Earliest prediction time after which every prediction is ok; inf if the last is not."""
    t_pred = np.asarray(t_pred)
    ok = np.asarray(ok, dtype=bool)
    if ok.size == 0 or not ok[-1]:
        return float("inf")
    bad = np.flatnonzero(~ok)
    return float(t_pred[0] if bad.size == 0 else t_pred[bad[-1] + 1])


def interval_coverage(lo: np.ndarray, hi: np.ndarray, truth: np.ndarray) -> float:
    """Fraction of intervals [lo, hi] that contain the truth."""
    truth = np.asarray(truth)
    return float(np.mean((np.asarray(lo) <= truth) & (truth <= np.asarray(hi))))


def early_miss(lo: np.ndarray, truth: np.ndarray) -> float:
    """Fraction of predictions whose true RUL lies below the interval's lower end: the valve
    reached end of life before the interval said it could, the miss a maintenance plan built on
    the interval does not survive (a calibrated 90% interval has 5% of them)."""
    return float(np.mean(np.asarray(truth) < np.asarray(lo)))


def relative_width(lo: np.ndarray, hi: np.ndarray, truth: np.ndarray) -> float:
    """Median of (hi - lo) / truth."""
    return float(np.median((np.asarray(hi) - np.asarray(lo)) / np.asarray(truth)))


def steadiness(t_pred: np.ndarray, rul_pred: np.ndarray, rul_true: np.ndarray) -> np.ndarray:
    """|RUL_k+1 - (RUL_k - (t_k+1 - t_k))| / true RUL_k+1 for consecutive predictions, shape (n-1,):
    how far each prediction moved beyond the usage time that passed, relative to the truth."""
    t_pred = np.asarray(t_pred, dtype=np.float64)
    rul_pred = np.asarray(rul_pred, dtype=np.float64)
    expected = rul_pred[:-1] - np.diff(t_pred)
    return np.abs(rul_pred[1:] - expected) / np.asarray(rul_true, dtype=np.float64)[1:]
