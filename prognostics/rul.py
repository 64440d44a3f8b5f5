"""From the filter's state distribution to RUL and EOL distributions (eqs. 20, 21, 26).

Draws of (b, w_b) from the filter's Gaussian go through eq. 26 (or Algorithm 1 outside the
surrogate's domain), are divided by draws of the moving fraction (eq. 20), and give the mean
and percentiles of RUL in usage time; EOL = time of prediction + RUL (eq. 21).

Beyond the paper, a wear trend learned from the filter's history corrects for a lumped wear
rate that grows with damage. With both wear modes acting, the lumped friction
b_l = b R / R0 grows as b_l' = [w_b + w_R b^2 / K^2] b_l omega^2 (differentiate b R / R0 and use
the quasi-steady speed of eq. 18): the resistance term enters scaled by the true friction
squared, so the lumped rate rises as the valve wears and a constant-rate prediction is
optimistic early in life. The trend is a straight line of the estimated w_b against the
estimated b; the predictor integrates db/dt = (w + slope (b' - b)) b' omega_ss(b')^2 to EOL,
which reduces exactly to eq. 26 when the slope is zero.

Decisions: draws with w_b <= 0 (or a trend that stops wear before EOL) never reach EOL and get
RUL = rul_cap_s, counted in ``unbounded_fraction``; draws already past the threshold get
RUL = 0. Percentiles need more than the 2n+1 sigma points can give for a quantity proportional
to 1/w_b, so a fixed set of deterministic draws (seeded, the same for every prediction) is
used; each prediction costs a constant amount of work.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from prognostics.surrogate import SurrogateFit, simulate_to_eol_many
from prognostics.usage import FractionEstimate
from prognostics.valve import FULL_STROKE_RAD, ValveParams

N_DRAWS = 1000
DRAW_SEED = 20150101
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(12)
_SUMMARY_LEVELS = np.array([0.05, 0.10, 0.50, 0.95])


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


def quasi_steady_life_integral(params: ValveParams, b: np.ndarray) -> np.ndarray:
    """w_b * RUL_100% when the valve always runs at its steady speed: the integral of
    db / (b omega_ss(b)^2) from b to the EOL friction, in closed form. Shape of ``b``."""
    k2 = params.motor_constant**2
    r = params.resistance
    b_eol = params.eol_friction
    b = np.minimum(np.asarray(b, dtype=np.float64), b_eol)
    b = np.maximum(b, 1e-12)
    g = (k2 * k2 * np.log(b_eol / b) + 2.0 * k2 * r * (b_eol - b) + 0.5 * r * r * (b_eol**2 - b**2))
    return g / (params.supply_voltage**2 * k2)


def trend_life_integral(params: ValveParams, b: np.ndarray, w: np.ndarray, slope: float) -> np.ndarray:
    """RUL_100% with the wear rate changing along the trend: the integral of
    db' / ((w + slope (b' - b)) b' omega_ss(b')^2) from b to the EOL friction, shape of ``b``.

    Infinite where the trend's rate is not positive somewhere on the way.
    """
    b = np.asarray(b, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    b_eol = params.eol_friction
    lo = np.minimum(b, b_eol)[..., None]
    half = 0.5 * (b_eol - lo)
    nodes = lo + half * (1.0 + _GL_NODES)
    k = params.motor_constant
    omega = params.supply_voltage * k / (k * k + nodes * params.resistance)
    rate = w[..., None] + slope * (nodes - lo)
    end_rate = w + slope * (b_eol - lo[..., 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        integrand = 1.0 / (rate * nodes * omega * omega)
        out = half[..., 0] * (integrand @ _GL_WEIGHTS)
    bad = (w <= 0) | (end_rate <= 0)
    return np.where(bad, np.inf, out)


@dataclass(frozen=True, slots=True)
class WearTrend:
    """Sufficient statistics of the filter's (b, w_b) history after convergence."""

    n: int = 0
    sum_b: float = 0.0
    sum_w: float = 0.0
    sum_bb: float = 0.0
    sum_bw: float = 0.0
    sum_ww: float = 0.0
    pending_s: float = 0.0  # usage time since the last recorded point

    def slope(self, params: ValveParams, min_span: float) -> float:
        """d w_b / d b, shrunk towards 0 by the squared correlation; 0 until the friction
        estimates span ``min_span`` of the way from new to EOL."""
        if self.n < 20:
            return 0.0
        mb = self.sum_b / self.n
        mw = self.sum_w / self.n
        var_b = self.sum_bb / self.n - mb * mb
        var_w = self.sum_ww / self.n - mw * mw
        cov = self.sum_bw / self.n - mb * mw
        if var_b <= 0 or var_w <= 0:
            return 0.0
        span = math.sqrt(12.0 * var_b)  # the range of a uniformly covered interval
        if span < min_span * (params.eol_friction - params.friction):
            return 0.0
        r2 = cov * cov / (var_b * var_w)
        return cov / var_b * r2

    def residual_wear_var(self, slope: float) -> float | None:
        """Variance of the w_b estimates about the trend line (None until 30 points)."""
        if self.n < 30:
            return None
        mb = self.sum_b / self.n
        mw = self.sum_w / self.n
        var_b = self.sum_bb / self.n - mb * mb
        var_w = self.sum_ww / self.n - mw * mw
        cov = self.sum_bw / self.n - mb * mw
        return max(var_w - 2.0 * slope * cov + slope * slope * var_b, 0.0)

    def add(self, b: np.ndarray, w: np.ndarray, pending_s: float) -> "WearTrend":
        return WearTrend(n=self.n + int(b.size), sum_b=self.sum_b + float(b.sum()),
                         sum_w=self.sum_w + float(w.sum()), sum_bb=self.sum_bb + float((b * b).sum()),
                         sum_bw=self.sum_bw + float((b * w).sum()), sum_ww=self.sum_ww + float((w * w).sum()),
                         pending_s=pending_s)

    def to_dict(self) -> dict:
        return {"n": self.n, "sum_b": self.sum_b, "sum_w": self.sum_w, "sum_bb": self.sum_bb,
                "sum_bw": self.sum_bw, "sum_ww": self.sum_ww, "pending_s": self.pending_s}

    @classmethod
    def from_dict(cls, d: dict) -> "WearTrend":
        return cls(**{k: (int(v) if k == "n" else float(v)) for k, v in d.items()})


@dataclass(frozen=True, slots=True)
class Summary:
    mean: float
    p05: float
    p10: float
    p50: float
    p95: float

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "p05": self.p05, "p10": self.p10, "p50": self.p50, "p95": self.p95}

    @classmethod
    def of(cls, x: np.ndarray) -> "Summary":
        """Mean and percentiles (linear interpolation, as numpy's default) of draws ``x`` (m,)."""
        xs = np.sort(x)
        pos = _SUMMARY_LEVELS * (xs.size - 1)
        lo = np.floor(pos).astype(np.intp)
        hi = np.minimum(lo + 1, xs.size - 1)
        q = xs[lo] + (pos - lo) * (xs[hi] - xs[lo])
        return cls(mean=float(xs.mean()), p05=float(q[0]), p10=float(q[1]), p50=float(q[2]), p95=float(q[3]))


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


def rul_distribution(params: ValveParams, surrogate: SurrogateFit | None, mean_bw: np.ndarray,
                     cov_bw: np.ndarray, fraction: FractionEstimate, usage_time_s: float, *,
                     trend_slope: float = 0.0, rul_cap_s: float = 1e9,
                     draws: tuple[np.ndarray, np.ndarray] | None = None) -> RulDistribution:
    """Map N(mean_bw, cov_bw) over (b, w_b) and the moving-fraction posterior to RUL.

    mean_bw (2,), cov_bw (2, 2); ``draws`` are (z (m, 2) standard normals, u (m,) uniforms).
    """
    z, u = draws if draws is not None else standard_draws()
    cov = 0.5 * (cov_bw + cov_bw.T)
    try:
        chol = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        chol = np.diag(sd)
    bw = mean_bw + z @ chol.T
    b, w = bw[:, 0], bw[:, 1]
    b_eol = params.eol_friction
    rul100 = np.full(b.shape, rul_cap_s)
    alive = (b < b_eol) & (w > 0)
    rul100[b >= b_eol] = 0.0
    inside = np.zeros(b.shape, dtype=bool)
    if surrogate is not None and surrogate.success:
        inside = alive & surrogate.domain.contains(b, w)
        rul100[inside] = surrogate.rul_full_motion_s(b[inside], w[inside])
    outside = np.flatnonzero(alive & ~inside)
    if outside.size:  # Algorithm 1 directly: never extrapolate the fit
        rul100[outside] = simulate_to_eol_many(b[outside], w[outside], params.model_vector(),
                                               params.min_steady_speed, rul_cap_s)
    if trend_slope != 0.0 and np.any(alive):
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = trend_life_integral(params, b[alive], w[alive], trend_slope) / (
                quasi_steady_life_integral(params, b[alive]) / w[alive])
        rul100[alive] = np.where(np.isfinite(ratio), rul100[alive] * ratio, rul_cap_s)
    rul100 = np.minimum(rul100, rul_cap_s)
    f = np.clip(fraction.ppf_fast(u), 1e-6, 1.0)
    rul = np.minimum(rul100 / f, rul_cap_s)  # eq. 20
    k = params.motor_constant
    speed = params.supply_voltage * k / (k * k + np.maximum(b, 1e-12) * params.resistance)
    return RulDistribution(
        rul_full_motion_s=Summary.of(rul100),
        rul_s=Summary.of(rul),
        eol_usage_s=Summary.of(usage_time_s + rul),  # eq. 21
        unbounded_fraction=float(np.mean(rul >= rul_cap_s)),
        in_domain_fraction=float(np.mean(inside)) if surrogate is not None else 0.0,
        steady_speed_mean=float(np.mean(speed)),
        steady_speed_std=float(np.std(speed)),
        trend_slope=float(trend_slope),
    )


def stroke_time_s(params: ValveParams, steady_speed: float) -> float:
    """90-degree stroke time at ``steady_speed``, s."""
    return FULL_STROKE_RAD / steady_speed if steady_speed > 0 else math.inf
