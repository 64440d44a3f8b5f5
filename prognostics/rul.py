"""From the filter's state distribution to RUL and EOL distributions (eqs. 20, 21, 26).

Draws of (b, w_b) from the filter's Gaussian go through eq. 26 (or Algorithm 1 outside the
surrogate's domain), are divided by draws of the moving fraction (eq. 20), and give the mean
and percentiles of RUL in usage time; EOL = time of prediction + RUL (eq. 21).

Beyond the paper, a wear trend learned from the filter's history corrects for a lumped wear
rate that grows with damage. With both wear modes acting, the lumped friction
b_l = b R / R0 grows as b_l' = [w_b + w_R b^2 / K^2] b_l omega^2 (differentiate b R / R0 and use
the quasi-steady speed of eq. 18): the resistance term enters scaled by the true friction
squared, so the lumped rate w rises as the valve wears and a constant-rate prediction is
optimistic early in life. Along the way dw / d ln b_l = 2 w_b (1 - w_b / w): the resistance
part v = w - w_b grows as dv / d ln b_l = 2 w_b v / w (zero for one wear mode alone), a path in
closed form once the share of friction wear q = w_b / w is known at one friction. The trend is
the least-squares line of the estimated w_b against the log of the estimated b; its mean and
slope fix q at the history's centroid up to its mirror 1 - q (``friction_wear_shares``), and the
rate ahead follows each of the two paths (``RateProfile``), alternate draws taking either. The
predictor integrates db/dt = w(b') b' omega_ss(b')^2 to EOL along them, which reduces exactly to
eq. 26 when the slope is zero; a negative slope, which neither mode gives, is extrapolated as
the line w + slope ln(b' / b), no steeper than the steepest rise the two modes give (w / 2, at
q = 1/2): a short history's noise then moves the rate ahead, it does not stop the wear.

Decisions: w_b is drawn through its logarithm, so every draw wears; draws whose trend stops wear
before EOL never reach it and get RUL = rul_cap_s, counted in ``unbounded_fraction``; draws already past the threshold get
RUL = 0. Percentiles need more than the 2n+1 sigma points can give for a quantity proportional
to 1/w_b, so a fixed set of deterministic draws (seeded, the same for every prediction) is
used; each prediction costs a constant amount of work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from numba import njit

from prognostics.surrogate import SurrogateFit, simulate_to_eol
from prognostics.usage import FractionEstimate, ShareEstimate
from prognostics.valve import (
    FASTMATH,
    FULL_STROKE_RAD,
    M_MOTOR_CONSTANT,
    M_RESISTANCE,
    M_SUPPLY_VOLTAGE,
    ValveParams,
    eq26_life,
    steady_speed_at,
)

N_DRAWS = 1000
DRAW_SEED = 20150101
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(12)
_SUMMARY_LEVELS = np.array([0.05, 0.10, 0.50, 0.95])
_FLAT_PROFILE = np.ones((2, 2))  # the inverse ratio of a constant rate
LOG_SERIES_REACH = 0.02  # how far from the mean friction's node logs a draw's come from a series (``_rul_draws``)


@lru_cache(maxsize=4)
def standard_draws(n: int = N_DRAWS, seed: int = DRAW_SEED) -> tuple[np.ndarray, np.ndarray]:
    """Fixed draws: standard normals (n, 2) and uniforms (n,), antithetic in the normals."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((n // 2, 2))
    z = np.concatenate([z, -z])
    u = (np.arange(z.shape[0]) + rng.uniform(size=z.shape[0])) / z.shape[0]  # stratified
    rng.shuffle(u)
    z.setflags(write=False)
    u.setflags(write=False)
    return z, u


@njit(cache=True, fastmath=FASTMATH)
def _quasi_steady_life(b, k, r, vu, b_eol):
    """w_b * RUL_100% at steady speed: the integral of db / (b omega_ss(b)^2) from b to b_eol."""
    b = min(max(b, 1e-12), b_eol)
    return _quasi_steady_life_log(b, math.log(b_eol / b), k, r, vu, b_eol)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _quasi_steady_life_log(b, log_eol, k, r, vu, b_eol):
    """``_quasi_steady_life`` at 0 < b <= b_eol given log_eol = ln(b_eol / b)."""
    k2 = k * k
    g = k2 * k2 * log_eol + 2.0 * k2 * r * (b_eol - b) + 0.5 * r * r * (b_eol * b_eol - b * b)
    return g / (vu * vu * k2)


@njit(cache=True, fastmath=FASTMATH)
def _trend_life(b, w, slope, k, r, vu, b_eol, nodes, weights):
    """RUL_100% when the wear rate follows w + slope ln(b' / b): Gauss-Legendre on [b, b_eol].

    inf where the rate is not positive somewhere on the way.
    """
    lo = min(b, b_eol)
    logs = np.empty(nodes.shape[0] + 1)
    _node_logs(lo, b_eol, nodes, logs)
    return _trend_life_logs(lo, w, slope, k, r, vu, b_eol, nodes, weights, logs)


@njit(cache=True, fastmath=FASTMATH)
def _node_logs(lo, b_eol, nodes, out):
    """ln(x_i / lo) at the Gauss-Legendre nodes x_i on [lo, b_eol], then ln(b_eol / lo), into out."""
    half = 0.5 * (b_eol - lo)
    for i in range(nodes.shape[0]):
        out[i] = math.log((lo + half * (1.0 + nodes[i])) / lo)
    out[nodes.shape[0]] = math.log(b_eol / lo)


@njit(cache=True, fastmath=FASTMATH)
def _trend_life_logs(lo, w, slope, k, r, vu, b_eol, nodes, weights, logs):
    """``_trend_life`` from lo = min(b, b_eol) given ``_node_logs``' values."""
    if w <= 0.0 or w + slope * logs[nodes.shape[0]] <= 0.0:
        return math.inf
    half = 0.5 * (b_eol - lo)
    k2 = k * k
    acc = 0.0
    for i in range(nodes.shape[0]):
        x = lo + half * (1.0 + nodes[i])
        c = k2 + x * r  # 1 / (x omega_ss(x)^2) = (k^2 + x R)^2 / (x Vu^2 k^2)
        acc += weights[i] * c * c / ((w + slope * logs[i]) * x)
    return half * acc / (vu * vu * k2)


@njit(cache=True, fastmath=FASTMATH)
def _resistance_part(q, delta):
    """The resistance part n of the lumped rate, in units of the rate at a reference friction, at
    ``delta`` = ln(b / b_ref) when friction wear makes the share ``q`` of the rate there (0 < q < 1).

    With both wear modes, w = w_b + v and dv / d ln b = 2 w_b v / w (module docstring), so
    ln(b / b_ref) = ln(n / n_ref) / 2 + (n - n_ref) / (2 q) with n_ref = 1 - q. Newton in ln n;
    the function is convex and increasing there, so from the right it converges monotonically.
    """
    n_ref = 1.0 - q
    u = math.log(n_ref) + 2.0 * max(delta, 0.0)  # ignores the linear term: at or right of the root
    for _ in range(60):
        e = math.exp(u)
        g = 0.5 * (u - math.log(n_ref)) + (e - n_ref) / (2.0 * q) - delta
        step = g / (0.5 + e / (2.0 * q))
        u -= step
        if abs(step) < 1e-13:
            break
    return math.exp(u)


@njit(cache=True, fastmath=FASTMATH)
def _profile_table(q, start, span, offset, out):
    """log of the rate, in units of the rate at the reference friction, plus ``offset``, on a
    uniform grid of ln(b' / b) from 0 to span into out, for a valve whose current friction b lies
    ``start`` above the reference one in ln b."""
    m = out.shape[0]
    for j in range(m):
        out[j] = math.log(q + _resistance_part(q, start + span * j / (m - 1))) + offset


@njit(cache=True, fastmath=FASTMATH)
def _profile_life(b, w, span, inverse_ratio, row, k, r, vu, b_eol, nodes, weights):
    """RUL_100% when the wear rate from ``b`` on is w / inverse_ratio[row] at ln(b' / b)
    (inverse_ratio (2, m) tabulated from 0 to span, held beyond): Gauss-Legendre on [b, b_eol].
    The inverse is interpolated, not the log: the integrand takes it as it is (no exp per node)."""
    lo = min(b, b_eol)
    logs = np.empty(nodes.shape[0] + 1)
    _node_logs(lo, b_eol, nodes, logs)
    return _profile_life_logs(lo, w, span, inverse_ratio, row, k, r, vu, b_eol, nodes, weights, logs)


@njit(cache=True, fastmath=FASTMATH)
def _profile_life_logs(lo, w, span, inverse_ratio, row, k, r, vu, b_eol, nodes, weights, logs):
    """``_profile_life`` from lo = min(b, b_eol) given ``_node_logs``' values."""
    if w <= 0.0:
        return math.inf
    half = 0.5 * (b_eol - lo)
    k2 = k * k
    m = inverse_ratio.shape[1]
    per_step = (m - 1) / span
    acc = 0.0
    for i in range(nodes.shape[0]):
        x = lo + half * (1.0 + nodes[i])
        pos = logs[i] * per_step
        if pos >= m - 1:
            inv = inverse_ratio[row, m - 1]
        else:
            j = int(pos)
            inv = inverse_ratio[row, j] + (pos - j) * (inverse_ratio[row, j + 1] - inverse_ratio[row, j])
        c = k2 + x * r
        acc += weights[i] * c * c * inv / x
    return half * acc / (w * vu * vu * k2)


@njit(cache=True)
def _quasi_steady_many(b, k, r, vu, b_eol):
    out = np.empty(b.shape[0])
    for i in range(b.shape[0]):
        out[i] = _quasi_steady_life(b[i], k, r, vu, b_eol)
    return out


@njit(cache=True)
def _trend_many(b, w, slope, k, r, vu, b_eol, nodes, weights):
    out = np.empty(b.shape[0])
    for i in range(b.shape[0]):
        out[i] = _trend_life(b[i], w[i], slope, k, r, vu, b_eol, nodes, weights)
    return out


def quasi_steady_life_integral(params: ValveParams, b: np.ndarray) -> np.ndarray:
    """w_b * RUL_100% when the valve always runs at its steady speed: the integral of
    db / (b omega_ss(b)^2) from b to the EOL friction, in closed form. Shape (m,)."""
    b = np.ascontiguousarray(np.atleast_1d(b), dtype=np.float64)
    return _quasi_steady_many(b, params.motor_constant, params.resistance, params.supply_voltage,
                              params.eol_friction)


def trend_life_integral(params: ValveParams, b: np.ndarray, w: np.ndarray, slope: float) -> np.ndarray:
    """RUL_100% with the wear rate changing along the trend: the integral of
    db' / ((w + slope ln(b' / b)) b' omega_ss(b')^2) from b to the EOL friction, shape (m,).

    Infinite where the trend's rate is not positive somewhere on the way.
    """
    b = np.ascontiguousarray(np.atleast_1d(b), dtype=np.float64)
    w = np.ascontiguousarray(np.broadcast_to(w, b.shape), dtype=np.float64)
    return _trend_many(b, w, float(slope), params.motor_constant, params.resistance, params.supply_voltage,
                       params.eol_friction, _GL_NODES, _GL_WEIGHTS)


def profile_life_integral(params: ValveParams, b: np.ndarray, w: np.ndarray, log_ratio: np.ndarray,
                          span: float) -> np.ndarray:
    """RUL_100% when the wear rate from each b on is w times exp(log_ratio) at ln(b' / b)
    (log_ratio tabulated on a uniform grid from 0 to ``span``, held beyond), shape (m,)."""
    b = np.ascontiguousarray(np.atleast_1d(b), dtype=np.float64)
    w = np.ascontiguousarray(np.broadcast_to(w, b.shape), dtype=np.float64)
    table = np.exp(-np.atleast_2d(np.asarray(log_ratio, dtype=np.float64)))
    return np.array([_profile_life(b[i], w[i], float(span), table, 0, params.motor_constant, params.resistance,
                                   params.supply_voltage, params.eol_friction, _GL_NODES, _GL_WEIGHTS)
                     for i in range(b.size)])


def wear_rate_for_life(params: ValveParams, life_motion_s: float) -> float:
    """Lumped wear rate that takes a new valve to EOL in ``life_motion_s`` of continuous
    full-speed motion (eq. 26's quasi-steady form), s/rad^2."""
    return float(quasi_steady_life_integral(params, np.array([params.friction]))[0] / life_motion_s)


PROFILE_POINTS = 33  # grid of the rate's profile ahead (its inverse linear between points: lives within 2e-5)


def friction_wear_shares(rate: float, slope: float) -> tuple[float, float]:
    """The two shares q of the lumped wear rate due to friction wear that give the trend's
    ``slope`` d w / d ln b = 2 q (1 - q) w at ``rate`` w (0 < slope; both 1/2 where the slope is
    w / 2 or more): friction wear leading (q >= 1/2), then resistance wear leading (q = 1 - that).

    The line through the history cannot tell them apart (its curvature, which could, drowns in
    the filter's scatter), and they part ahead: where friction leads the resistance part is
    small and grows fastest. On noise-free lives of the tuning family (family 101) the right root
    took the rate's growth to EOL within 0.5%, the wrong one 2-3% short or up to 9% long, the
    straight line 0.5-11% long. The prediction draws from both.
    """
    root = 0.5 * math.sqrt(max(1.0 - 2.0 * slope / rate, 0.0))
    return 0.5 + root, 0.5 - root


@dataclass(frozen=True, slots=True)
class RateProfile:
    """The lumped wear rate ahead of the current friction b, relative to the trend's rate there
    (``WearTrend.rate_at``): log(rate(b') / rate(b)) on a uniform grid of ln(b' / b) from 0 to
    ``span`` (held beyond), for each of the two wear-mode splits the trend allows
    (``friction_wear_shares``); the draws alternate between them."""

    span: float
    log_ratio: np.ndarray  # (2, PROFILE_POINTS): friction wear leading, resistance wear leading


@dataclass(frozen=True, slots=True)
class WearTrend:
    """Sufficient statistics of the filter's (ln b, w_b) history after convergence."""

    n: int = 0
    sum_lb: float = 0.0  # of ln b
    sum_w: float = 0.0
    sum_lblb: float = 0.0
    sum_lbw: float = 0.0
    sum_ww: float = 0.0
    pending_s: float = 0.0  # usage time since the last recorded point

    def _moments(self) -> tuple[float, float, float, float, float]:
        """(mean ln b, mean w, var ln b, var w, cov ln b w) of the recorded points (n > 0)."""
        mx = self.sum_lb / self.n
        mw = self.sum_w / self.n
        return (mx, mw, self.sum_lblb / self.n - mx * mx, self.sum_ww / self.n - mw * mw,
                self.sum_lbw / self.n - mx * mw)

    def slope(self, params: ValveParams, min_span: float) -> float:
        """d w_b / d ln b by least squares; 0 until the friction estimates span ``min_span`` of the
        way from new to EOL in ln b (its uncertainty is ``slope_var``, which the predictor draws in).

        A fall is bounded by half the mean rate, the steepest rise the two wear modes give
        (2 q (1 - q) w at q = 1/2): neither gives a fall, so it is the history's noise, and
        along a steeper line a short history's scatter would stop the wear before EOL (the
        line stays positive for a friction growth of e^2, past the supported envelope's)."""
        if self.n < 20:
            return 0.0
        _, mw, var_x, var_w, cov = self._moments()
        if var_x <= 0 or var_w <= 0:
            return 0.0
        span = math.sqrt(12.0 * var_x)  # the range of a uniformly covered interval
        if span < min_span * math.log(params.eol_friction / params.friction):
            return 0.0
        return max(cov / var_x, -0.5 * mw) if mw > 0.0 else cov / var_x

    def rate_at(self, b: float, slope: float) -> float | None:
        """The trend's wear rate at friction ``b`` (None until 30 points): where the slope is
        positive, the mean of the two paths both wear modes allow (``friction_wear_shares``)
        from the history's centroid; along the line otherwise (a falling rate, which neither
        wear mode gives, is the history's noise)."""
        if self.n < 30:
            return None
        mx, mw, _, _, _ = self._moments()
        if slope > 0.0 and mw > 0.0:
            return mw * sum(q + _resistance_part(q, math.log(b) - mx) for q in friction_wear_shares(mw, slope)) / 2.0
        return mw + slope * (math.log(b) - mx)

    def profile(self, b: float, slope: float, span: float, *, rate: float | None = None) -> RateProfile | None:
        """How the rate changes from friction ``b`` on, out to ``span`` in ln b; None where the
        prediction's rate is constant or follows the line (slope <= 0, or under 30 points).
        ``rate``: ``rate_at(b, slope)`` where the caller has it already (computed here otherwise)."""
        if rate is None:
            rate = self.rate_at(b, slope)
        if rate is None or not slope > 0.0 or not span > 0.0 or not rate > 0.0:
            return None
        mx, mw, _, _, _ = self._moments()
        table = np.empty((2, PROFILE_POINTS))
        for row, q in enumerate(friction_wear_shares(mw, slope)):
            _profile_table(q, math.log(b) - mx, span, math.log(mw / rate), table[row])
        return RateProfile(span=span, log_ratio=table)

    def slope_var(self, residual_var: float, independent: float) -> float | None:
        """Variance of the slope's estimate from ``independent`` stretches of history whose
        w_b scatters by ``residual_var`` about the line (None until 30 points)."""
        if self.n < 30:
            return None
        var_x = self._moments()[2]
        if var_x <= 0:
            return None
        return residual_var / (independent * var_x)

    def residual_wear_var(self, slope: float) -> float | None:
        """Variance of the w_b estimates about the trend line (None until 30 points)."""
        if self.n < 30:
            return None
        _, _, var_x, var_w, cov = self._moments()
        return max(var_w - 2.0 * slope * cov + slope * slope * var_x, 0.0)

    def add(self, b: np.ndarray, w: np.ndarray, pending_s: float) -> "WearTrend":
        """Record points of friction ``b`` (N m s/rad) and wear rate ``w``."""
        x = np.log(b)
        total = np.add.reduce  # what ndarray.sum() calls, without its Python-level wrapper
        return WearTrend(n=self.n + int(x.size), sum_lb=self.sum_lb + float(total(x, axis=None)),
                         sum_w=self.sum_w + float(total(w, axis=None)),
                         sum_lblb=self.sum_lblb + float(total(x * x, axis=None)),
                         sum_lbw=self.sum_lbw + float(total(x * w, axis=None)),
                         sum_ww=self.sum_ww + float(total(w * w, axis=None)),
                         pending_s=pending_s)

    def to_dict(self) -> dict:
        return {"n": self.n, "sum_lb": self.sum_lb, "sum_w": self.sum_w, "sum_lblb": self.sum_lblb,
                "sum_lbw": self.sum_lbw, "sum_ww": self.sum_ww, "pending_s": self.pending_s}

    @classmethod
    def from_dict(cls, d: dict) -> "WearTrend":
        if "sum_lb" not in d:
            # a trend stored when the line ran against b itself: its sums cannot be turned into
            # sums of ln b, so it starts again (the prognosis is `learning` for 30 points)
            return cls()
        if d.keys() == _TREND_FIELDS:  # every field, as to_dict writes them: no per-key dispatch
            return cls(int(d["n"]), float(d["sum_lb"]), float(d["sum_w"]), float(d["sum_lblb"]), float(d["sum_lbw"]),
                       float(d["sum_ww"]), float(d["pending_s"]))
        return cls(**{k: (int(v) if k == "n" else float(v)) for k, v in d.items()})


_TREND_FIELDS = frozenset(WearTrend.__slots__)


@dataclass(frozen=True, slots=True)
class Summary:
    mean: float
    p05: float
    p10: float
    p50: float
    p95: float

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "p05": self.p05, "p10": self.p10, "p50": self.p50, "p95": self.p95}


@dataclass(frozen=True, slots=True)
class RulDistribution:
    """RUL at full motion and corrected for usage (eq. 20), EOL in usage time (eq. 21)."""

    rul_full_motion_s: Summary
    rul_s: Summary
    eol_usage_s: Summary
    unbounded_fraction: float  # share of draws that never reach EOL
    in_domain_fraction: float  # share of draws inside the surrogate's domain
    steady_speed_mean: float
    steady_speed_std: float
    trend_slope: float


@njit(cache=True, nogil=True, fastmath=FASTMATH)
def _interp(x, xp, fp):
    """Linear interpolation of one point on an increasing grid (clamped at the ends)."""
    n = xp.shape[0]
    if x <= xp[0]:
        return fp[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    t = (x - xp[lo]) / (xp[hi] - xp[lo])
    return fp[lo] + t * (fp[hi] - fp[lo])


@njit(cache=True, nogil=True)
def _select(y, k, lo, hi):
    """Reorder y[lo..hi] (no NaN) so that y[k] holds its sorted value, none larger before it and
    none smaller after (Wirth's selection: Hoare partitions about the value at k)."""
    while lo < hi:
        pivot = y[k]
        i, j = lo, hi
        while i <= j:
            while y[i] < pivot:
                i += 1
            while pivot < y[j]:
                j -= 1
            if i <= j:
                y[i], y[j] = y[j], y[i]
                i += 1
                j -= 1
        if j < k:
            lo = i
        if k < i:
            hi = j


@njit(cache=True, nogil=True)
def _select_many(y, ks):
    """Reorder y (no NaN) so that y[k] holds its sorted value for every k of the ascending ``ks``:
    each selection splits the range and the positions left for the next ones (~3n comparisons
    in all for a few ks, where one selection per k over what lies above the previous k, as
    np.partition does, takes ~2n each)."""
    m = ks.shape[0]
    stack = np.empty((2 * m + 2, 4), dtype=np.int64)  # (first k, last k, lo, hi) still to select
    stack[0, 0], stack[0, 1], stack[0, 2], stack[0, 3] = 0, m - 1, 0, y.shape[0] - 1
    top = 1
    while top > 0:
        top -= 1
        a, b, lo, hi = stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3]
        mid = (a + b) // 2
        k = ks[mid]
        _select(y, k, lo, hi)
        left, right = mid - 1, mid + 1
        while left >= a and ks[left] == k:
            left -= 1
        while right <= b and ks[right] == k:
            right += 1
        if left >= a:
            stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3] = a, left, lo, k - 1
            top += 1
        if right <= b:
            stack[top, 0], stack[top, 1], stack[top, 2], stack[top, 3] = right, b, k + 1, hi
            top += 1


@njit(cache=True, nogil=True)
def _order_statistics(x, ks):
    """x with the values at ``ks`` (ascending) where a sort would put them, as np.partition(x, ks)
    gives them. Its own selection when x holds no NaN and no zero (whose sign np.partition
    and this one may place differently among equal values); np.partition otherwise."""
    for i in range(x.shape[0]):
        if not (x[i] < 0.0 or x[i] > 0.0):
            return np.partition(x, ks)
    y = x.copy()
    _select_many(y, ks)
    return y


@njit(cache=True, nogil=True, fastmath=FASTMATH)
def _summary(x, levels, out):
    """Mean then linear-interpolated percentiles at ``levels`` of x (numpy's default method)."""
    n = x.shape[0]
    out[0] = x.mean()
    ks = np.empty(2 * levels.shape[0], dtype=np.int64)
    for j in range(levels.shape[0]):
        lo = int(math.floor(levels[j] * (n - 1)))
        ks[2 * j] = lo
        ks[2 * j + 1] = min(lo + 1, n - 1)
    y = _order_statistics(x, ks)  # order statistics only: O(n), not a full sort
    for j in range(levels.shape[0]):
        pos = levels[j] * (n - 1)
        lo = ks[2 * j]
        out[j + 1] = y[lo] + (pos - lo) * (y[ks[2 * j + 1]] - y[lo])


@njit(cache=True, nogil=True, fastmath=FASTMATH)
def _rul_draws(mean_b, mean_log_w, chol, z, u, f_p, f_q, coef, domain, use_surrogate, model, omega_min,
               b_eol, slope, use_profile, span, inverse_ratio, cap, nodes, weights, levels, stats, series_reach):
    """The draw loop of ``rul_distribution``; fills stats (2, 1 + len(levels)) for RUL_100% and
    RUL, returns (in-domain count, unbounded count, speed mean, speed std).

    Along a profile or a line, each draw needs ln(x_i / b) at the nodes x_i on [b, b_eol] and
    ln(b_eol / b). With x_i / b = 1 + c u_i (c = b_eol / b - 1, u_i = (1 + node_i) / 2), each is
    the mean friction's ln(1 + c_m u_i) plus log1p(e), e = (c - c_m) u_i / (1 + c_m u_i): a draw
    whose |e| stays within ``series_reach`` takes log1p(e) from its series to e^5 (a truncation
    below e^6 / 6, 1e-11 at 0.02) instead of 13 logs; the others, and all at series_reach 0,
    take the logs themselves."""
    k = model[M_MOTOR_CONSTANT]
    r = model[M_RESISTANCE]
    vu = model[M_SUPPLY_VOLTAGE]
    m = z.shape[0]
    use_logs = use_profile or slope != 0.0
    n_nodes = nodes.shape[0]
    logs = np.empty(n_nodes + 1)
    mean_logs = np.empty(n_nodes + 1)
    gain = np.empty(n_nodes + 1)  # d ln(1 + c u_i) / dc at the mean friction's c_m
    series = use_logs and series_reach > 0.0 and 1e-12 <= mean_b < b_eol
    c_mean = 0.0
    reach_c = 0.0  # the largest |c - c_m| the series serves
    if series:
        c_mean = b_eol / mean_b - 1.0
        _node_logs(mean_b, b_eol, nodes, mean_logs)
        for j in range(n_nodes + 1):
            unit = 0.5 * (1.0 + nodes[j]) if j < n_nodes else 1.0
            gain[j] = unit / (1.0 + c_mean * unit)
        reach_c = series_reach / gain[n_nodes]  # u / (1 + c_m u) is largest at u = 1
    rul100 = np.empty(m)
    rul = np.empty(m)
    inside = 0
    unbounded = 0
    s1 = 0.0
    s2 = 0.0
    for i in range(m):
        b = mean_b + chol[0, 0] * z[i, 0]
        w = math.exp(mean_log_w + chol[1, 0] * z[i, 0] + chol[1, 1] * z[i, 1])
        if b >= b_eol:
            x = 0.0
        else:
            if use_surrogate and domain[0] <= b <= domain[1] and domain[2] <= w <= domain[3]:
                x = eq26_life(coef[0], coef[1], coef[2], b, w)
                inside += 1
            else:  # Algorithm 1 directly: never extrapolate the fit
                x = simulate_to_eol(b, w, model, omega_min, cap)
            if use_logs:
                lo = min(b, b_eol)
                dc = b_eol / b - 1.0 - c_mean if series and b >= 1e-12 else math.inf
                if abs(dc) <= reach_c:
                    for j in range(n_nodes + 1):
                        e = dc * gain[j]
                        logs[j] = mean_logs[j] + e * (1.0 - e * (0.5 - e * (1.0 / 3.0 - e * (0.25 - 0.2 * e))))
                else:
                    _node_logs(lo, b_eol, nodes, logs)
                # the constant-rate life this scales; 0 when w overflowed (a draw far in the tail)
                if b >= 1e-12:
                    constant = _quasi_steady_life_log(b, logs[n_nodes], k, r, vu, b_eol) / w
                else:
                    constant = _quasi_steady_life(b, k, r, vu, b_eol) / w
                if not constant > 0.0:
                    ratio = math.inf
                elif use_profile:  # the two wear-mode splits on alternate draws
                    ratio = _profile_life_logs(lo, w, span, inverse_ratio, i % 2, k, r, vu, b_eol, nodes, weights,
                                               logs) / constant
                else:
                    ratio = _trend_life_logs(lo, w, slope, k, r, vu, b_eol, nodes, weights, logs) / constant
                x = x * ratio if math.isfinite(ratio) else cap
        x = min(x, cap)
        rul100[i] = x
        f = _interp(u[i], f_p, f_q)
        f = max(f, 1e-6)  # a moving fraction, or a growth share (which may exceed 1)
        y = min(x / f, cap)  # eq. 20
        rul[i] = y
        if y >= cap:
            unbounded += 1
        speed = steady_speed_at(max(b, 1e-12), k, r, vu)
        s1 += speed
        s2 += speed * speed
    _summary(rul100, levels, stats[0])
    _summary(rul, levels, stats[1])
    mean_speed = s1 / m
    return inside, unbounded, mean_speed, math.sqrt(max(s2 / m - mean_speed * mean_speed, 0.0))


def _cholesky_2x2(cov: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a 2x2 covariance, (2, 2); the independent factor if the
    correlation makes it indefinite (numpy's general routine costs more than the draws here)."""
    c00, c11 = max(float(cov[0, 0]), 0.0), max(float(cov[1, 1]), 0.0)
    c10 = 0.5 * (float(cov[0, 1]) + float(cov[1, 0]))
    l00 = math.sqrt(c00)
    l10 = c10 / l00 if l00 > 0 else 0.0
    rest = c11 - l10 * l10
    if rest < 0:
        return np.array([[l00, 0.0], [0.0, math.sqrt(c11)]])
    return np.array([[l00, 0.0], [l10, math.sqrt(rest)]])


# the kernel's view of a surrogate, built once per fit object: (use it, coefficients (3,),
# domain (4,) as friction min/max, wear min/max); keyed by identity, the fit being immutable
_SURROGATE_ARRAYS: dict[int, tuple[SurrogateFit | None, tuple[bool, np.ndarray, np.ndarray]]] = {}
_NO_SURROGATE = (False, np.zeros(3), np.array([0.0, -1.0, 0.0, -1.0]))


def _surrogate_arrays(surrogate: SurrogateFit | None) -> tuple[bool, np.ndarray, np.ndarray]:
    """(use, coefficients, domain) of ``surrogate`` for ``_rul_draws``, cached: building the two
    small arrays on every prediction cost more than looking them up."""
    if surrogate is None:
        return _NO_SURROGATE
    hit = _SURROGATE_ARRAYS.get(id(surrogate))
    if hit is not None and hit[0] is surrogate:
        return hit[1]
    if not surrogate.success:
        arrays = _NO_SURROGATE
    else:
        d = surrogate.domain
        arrays = (True, np.asarray(surrogate.coefficients, dtype=np.float64),
                  np.array([d.friction_min, d.friction_max, d.wear_min, d.wear_max], dtype=np.float64))
    if len(_SURROGATE_ARRAYS) >= 256:  # a service holds a few model versions; never grow without bound
        _SURROGATE_ARRAYS.clear()
    _SURROGATE_ARRAYS[id(surrogate)] = (surrogate, arrays)  # holding it keeps its id from being reused
    return arrays


def rul_distribution(params: ValveParams, surrogate: SurrogateFit | None, mean_bw: np.ndarray,
                     cov_bw: np.ndarray, fraction: FractionEstimate | ShareEstimate, usage_time_s: float, *,
                     trend_slope: float = 0.0, profile: RateProfile | None = None, rul_cap_s: float = 1e9,
                     draws: tuple[np.ndarray, np.ndarray] | None = None,
                     series_reach: float = LOG_SERIES_REACH) -> RulDistribution:
    """Map N(mean_bw, cov_bw) over (b, log w_b) and the moving-fraction posterior to RUL.

    mean_bw (2,), cov_bw (2, 2) as the filter carries them (w_b through its logarithm, so
    every draw wears); ``draws`` are (z (m, 2) standard normals, u (m,) uniforms). The rate
    ahead follows ``profile`` (each draw's rate scaled along it) when one is given, else the
    line w + trend_slope ln(b' / b) (constant for a zero slope). Along either, draws near the
    mean friction take their logs at the quadrature nodes from a series about the mean's
    (``_rul_draws``; 0: every draw its own logs).
    """
    z, u = draws if draws is not None else standard_draws()
    use, coef, domain = _surrogate_arrays(surrogate)
    f_p, f_q = fraction.quantile_grid()
    stats = np.empty((2, 1 + _SUMMARY_LEVELS.size))
    inside, unbounded, speed_mean, speed_std = _rul_draws(
        float(mean_bw[0]), float(mean_bw[1]), _cholesky_2x2(cov_bw), z, u, f_p, f_q, coef, domain, use,
        params.model_vector(), params.min_steady_speed, params.eol_friction, float(trend_slope), profile is not None,
        profile.span if profile is not None else 1.0, np.exp(-profile.log_ratio) if profile is not None else _FLAT_PROFILE,
        float(rul_cap_s), _GL_NODES, _GL_WEIGHTS, _SUMMARY_LEVELS, stats, float(series_reach))
    full_row, corrected_row = stats.tolist()  # Python floats, as float() of each would give
    m = z.shape[0]
    return RulDistribution(
        rul_full_motion_s=Summary(*full_row),
        rul_s=Summary(*corrected_row),
        eol_usage_s=Summary(*[float(usage_time_s) + v for v in corrected_row]),  # eq. 21
        unbounded_fraction=unbounded / m,
        in_domain_fraction=inside / m if surrogate is not None else 0.0,
        steady_speed_mean=speed_mean,
        steady_speed_std=speed_std,
        trend_slope=float(trend_slope),
    )


def stroke_time_s(params: ValveParams, steady_speed: float) -> float:
    """90-degree stroke time at ``steady_speed``, s."""
    return FULL_STROKE_RAD / steady_speed if steady_speed > 0 else math.inf
