"""Prognostics metrics (Saxena et al.): relative accuracy, alpha-lambda, convergence time,
interval coverage and width. Arrays are aligned per prediction, shape (n,).
"""

from __future__ import annotations

import numpy as np

from prognostics.calibration import Z90

# a type's 90% coverage is in the target band inside these (the family evaluation's figures)
COVERAGE_BAND = (0.85, 0.95)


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


def half_width_ratios(lo: np.ndarray, mid: np.ndarray, hi: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Each prediction's distance from its median to the truth over its interval's half-width on
    the truth's side, shape (n,): at most 1 where the interval holds the truth. 0 on the median;
    inf where the truth lies off the median and that half-width is zero or not a number (an
    unbounded median)."""
    lo, mid, hi, truth = (np.asarray(a, dtype=np.float64) for a in (lo, mid, hi, truth))
    above = truth >= mid
    gap = np.where(above, truth - mid, mid - truth)
    half = np.where(above, hi - mid, mid - lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(gap > 0.0, gap / half, 0.0)
    return np.where(np.isnan(k) | (k < 0.0), np.inf, k)


def quantile_or_inf(values: np.ndarray, level: float) -> float:
    """numpy's default (linear) quantile of ``values`` (no NaN), inf where it reaches an inf
    (numpy's interpolation would give NaN there); NaN for no values."""
    k = np.sort(np.asarray(values, dtype=np.float64))
    if not k.size:
        return float("nan")
    pos = level * (k.size - 1)
    below, above = k[int(np.floor(pos))], k[int(np.ceil(pos))]
    return float(above) if not np.isfinite(above) else float(below + (pos - np.floor(pos)) * (above - below))


def interval_scale_needed(lo: np.ndarray, mid: np.ndarray, hi: np.ndarray, truth: np.ndarray,
                          level: float = 0.9) -> float:
    """The factor on every interval's two half-widths about its median that would have made the
    intervals cover the truth for ``level`` of the predictions (the ``level`` quantile of
    ``half_width_ratios``). 1 is calibrated; 0.5 says the intervals were twice as wide as the
    errors needed."""
    return quantile_or_inf(half_width_ratios(lo, mid, hi, truth), level)


# the coverage a model's interval scale is set to from its ended lives (``scale_from_lives``):
# the band's upper edge. One life's coverage scatters from the next one's about as far as the
# band is wide, so aiming at its middle would put a quarter of the later lives below it; at
# the edge they fall above it more often than below (development families, docs/envelope.md)
LIVES_COVERAGE = COVERAGE_BAND[1]


def scale_from_lives(lives: list[tuple[float | np.ndarray, np.ndarray]],
                     level: float = LIVES_COVERAGE) -> float | None:
    """The ``lives_interval_scale`` (``FilterTuning``) for a model's next prognoses from its ended
    lives: the median over the lives of the scale that would have made ``level`` of each one's
    predictions hold the truth. Each life is (the lives_interval_scale its predictions were made
    with: one, or one per prediction; their ``half_width_ratios``); the half-widths scale with
    it, so a ratio r at scale s is r s at scale 1. The median, not a pool of all predictions: a
    life whose predictions were all off (a valve of another type under the model) moves it by
    one life's place, not by its share of the quantile. None without predictions, or where the
    median life needed no finite scale (unbounded medians)."""
    per_life = [quantile_or_inf(np.asarray(ratios, dtype=np.float64) * np.asarray(scale, dtype=np.float64), level)
                for scale, ratios in lives if np.size(ratios)]
    if not per_life:
        return None
    k = float(np.median(per_life))
    return k if np.isfinite(k) and k > 0.0 else None


def _positive_autocorrelation(errors: np.ndarray) -> np.ndarray:
    """Sample autocorrelation of a sequence at lags 0..n-1, kept up to the first lag at which it is
    no longer positive and 0 beyond; every lag 1 for a constant sequence. Shape (n,), n >= 1."""
    e = np.asarray(errors, dtype=np.float64)
    n = e.size
    d = e - e.mean()
    power = float(np.dot(d, d))
    if power <= 0.0:
        return np.ones(n)
    rho = np.zeros(n)
    rho[0] = 1.0
    for lag in range(1, n):
        r = float(np.dot(d[:-lag], d[lag:])) / power
        if r <= 0.0:
            break
        rho[lag] = r
    return rho


def independent_errors(errors: np.ndarray) -> float:
    """How many independent errors a sequence of consecutive prediction errors holds: its length
    over 1 + 2 * (its sample autocorrelations up to the first lag at which they are no longer
    positive); 1 for a constant sequence. A 90% interval's coverage over one life is a mean over
    these, not over every prediction: with n of them, a calibrated interval's coverage on one
    life scatters by about sqrt(0.09 / n)."""
    e = np.asarray(errors, dtype=np.float64)
    if e.size < 3:
        return float(e.size)
    if np.all(e == e[0]):
        return 1.0
    return float(e.size / (1.0 + 2.0 * sum(_positive_autocorrelation(e)[1:].tolist())))  # in lag order


def calibrated_band_share(errors: np.ndarray, band: tuple[float, float] = COVERAGE_BAND, *, draws: int = 400,
                          seed: int = 0) -> float:
    """The share of lives whose 90% coverage would fall inside ``band`` for a calibrated
    forecaster whose errors persist like ``errors`` (one life's consecutive errors): Gaussian
    sequences as long, with their sample autocorrelation up to its first non-positive lag (zero
    beyond), each covered where |e| <= Z90. How far per-life coverage can be held to a band
    depends on how few independent errors a life holds (``independent_errors``), not only on
    the intervals' calibration."""
    n = np.asarray(errors).size
    if n == 0:
        return float("nan")
    rho = _positive_autocorrelation(errors)
    lags = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    values, vectors = np.linalg.eigh(rho[lags])
    root = vectors * np.sqrt(np.clip(values, 0.0, None))  # the truncated sequence need not be positive definite
    sims = root @ np.random.default_rng(seed).standard_normal((n, draws))
    coverage = np.mean(np.abs(sims) <= Z90, axis=0)
    return float(np.mean((coverage >= band[0]) & (coverage <= band[1])))
