"""Moving fraction f_m: the share of usage time the valve moves, with its uncertainty.

Past usage need not repeat exactly, so f_m is treated as uncertain: usage time is cut into
blocks, the spread of the per-block fractions measures how much the fraction wanders, and
the long-run fraction gets a Beta posterior whose variance is that spread over the number of
blocks (plus a prior that dominates until a few blocks have been seen).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy import special

from prognostics.quantile_interpolation import Z05, Z95

# Until blocks are available, one independent observation of "moving or not" per this many
# seconds of usage is assumed (a few strokes).
PRIOR_CORRELATION_S = 20.0
# probabilities at evenly spaced normal scores: dense in the tails, where RUL percentiles look
_PPF_GRID = special.ndtr(np.linspace(-4.5, 4.5, 19))
_PPF_NORMAL_SCORES = special.ndtri(_PPF_GRID)  # the standard normal's quantiles there (ShareEstimate)


_FRACTION_LEVELS = np.array([0.05, 0.95])  # the fraction's reported percentiles (p05, p95)
_FRACTION_LEVELS.setflags(write=False)


@dataclass(frozen=True, slots=True)
class UsageState:
    """Running sums over usage time (seconds). Immutable; ``update`` returns a new one."""

    usage_s: float = 0.0
    moving_s: float = 0.0
    block_usage_s: float = 0.0  # the block being filled
    block_moving_s: float = 0.0
    blocks: int = 0  # completed blocks
    block_mean: float = 0.0  # Welford mean and sum of squares of completed block fractions
    block_m2: float = 0.0

    def to_dict(self) -> dict:
        return {"usage_s": self.usage_s, "moving_s": self.moving_s, "block_usage_s": self.block_usage_s,
                "block_moving_s": self.block_moving_s, "blocks": self.blocks,
                "block_mean": self.block_mean, "block_m2": self.block_m2}

    @classmethod
    def from_dict(cls, d: dict) -> "UsageState":
        if d.keys() == _USAGE_FIELDS:  # every field, as to_dict writes them: no per-key dispatch
            return cls(float(d["usage_s"]), float(d["moving_s"]), float(d["block_usage_s"]),
                       float(d["block_moving_s"]), int(d["blocks"]), float(d["block_mean"]), float(d["block_m2"]))
        return cls(**{k: (int(v) if k == "blocks" else float(v)) for k, v in d.items()})


_USAGE_FIELDS = frozenset(UsageState.__slots__)


@dataclass(frozen=True, slots=True)
class FractionEstimate:
    """Posterior of the long-run moving fraction: Beta(a, b)."""

    mean: float
    p05: float
    p95: float
    a: float
    b: float

    def quantile_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """(probabilities, quantiles) at 19 points, to interpolate for many draws at once."""
        return _PPF_GRID, special.betaincinv(self.a, self.b, _PPF_GRID)


def update_usage(state: UsageState, dt_usage_s: np.ndarray, moving_s: np.ndarray, block_s: float) -> UsageState:
    """Add samples: ``dt_usage_s`` (n,) usage seconds ending at each sample, ``moving_s`` (n,)
    the seconds of it spent moving.

    Blocks close when their usage time reaches ``block_s``; a sample's time goes to the block
    it ends in (blocks are a statistic, not an exact partition).
    """
    dt = np.asarray(dt_usage_s, dtype=np.float64)
    mv = np.asarray(moving_s, dtype=np.float64)
    # np.add.accumulate is what np.cumsum runs, less its Python wrapper
    cum_u = state.block_usage_s + np.add.accumulate(dt)
    cum_m = state.block_moving_s + np.add.accumulate(mv)
    blocks, mean, m2, start_u, start_m, _ = _close_blocks(cum_u, cum_m, cum_u, block_s, state.blocks,
                                                          state.block_mean, state.block_m2)
    rest_u = (cum_u[-1] - start_u) if cum_u.size else state.block_usage_s
    rest_m = (cum_m[-1] - start_m) if cum_m.size else state.block_moving_s
    total = np.add.reduce  # what ndarray.sum() calls, without its Python-level wrapper
    return UsageState(usage_s=state.usage_s + float(total(dt, axis=None)),
                      moving_s=state.moving_s + float(total(mv, axis=None)),
                      block_usage_s=float(rest_u), block_moving_s=float(rest_m), blocks=blocks,
                      block_mean=float(mean), block_m2=float(m2))


@njit(cache=True, nogil=True)
def _close_blocks(cum_u, cum_num, cum_den, block_s, blocks, mean, m2):
    """Close the blocks that the running sums (from the open block's start) complete: each
    block's ratio num/den goes into a Welford mean and sum of squares. Blocks close when their
    usage time ``cum_u`` (nondecreasing) reaches ``block_s``; a sample goes to the block it
    ends in.

    Returns (blocks, mean, m2, and the sums u, num, den where the open block starts). One scan:
    the first sample at or past each block's edge is where a binary search (np.searchsorted of
    cum_u - start) would find it, as the array form this replaced did.
    """
    start_u = start_n = start_d = 0.0
    # a microsecond of slack so that sums of sample periods land on block boundaries the
    # same way however the samples were batched
    edge = block_s - 1e-6
    n = cum_u.shape[0]
    j = 0
    while n and cum_u[n - 1] - start_u >= edge:
        while cum_u[j] - start_u < edge:
            j += 1
        den = cum_den[j] - start_d
        if den > 0.0:
            ratio = (cum_num[j] - start_n) / den
            blocks += 1
            delta = ratio - mean
            mean += delta / blocks
            m2 += delta * (ratio - mean)
        start_u, start_n, start_d = cum_u[j], cum_num[j], cum_den[j]
    return blocks, mean, m2, start_u, start_n, start_d


def moving_fraction(state: UsageState, block_s: float) -> FractionEstimate:
    """Beta posterior of the long-run moving fraction (uniform prior before any usage)."""
    if state.usage_s <= 0.0:
        a = b = 1.0
    else:
        f = min(max(state.moving_s / state.usage_s, 1e-6), 1.0 - 1e-6)
        # prior: one independent look per PRIOR_CORRELATION_S of usage
        n_prior = 1.0 + state.usage_s / PRIOR_CORRELATION_S
        var = f * (1.0 - f) / (n_prior + 1.0)
        if state.blocks >= 3:
            block_var = state.block_m2 / (state.blocks - 1)
            # variance of the long-run mean; floored at the binomial value of the block count
            var_blocks = max(block_var, f * (1.0 - f) * 1e-4) / state.blocks
            w = state.blocks / (state.blocks + 3.0)
            var = w * var_blocks + (1.0 - w) * var
        conc = max(f * (1.0 - f) / var - 1.0, 2.0)
        a, b = f * conc, (1.0 - f) * conc
    q = special.betaincinv(a, b, _FRACTION_LEVELS)
    return FractionEstimate(mean=a / (a + b), p05=float(q[0]), p95=float(q[1]), a=float(a), b=float(b))


# usage time per block of the growth share (friction grows ~1% of its way to EOL per block)
GROWTH_BLOCK_S = 600.0
# spread of log(share / moving fraction) before the friction's growth has been seen: the
# growth share is the moving fraction times how fast the valve moves while it moves (strokes
# that accelerate, creep through small steps and brake wear it less than steady motion)
SHARE_PRIOR_LOG_STD = 0.15
RECENCY_POWER = 2.0  # weights u^2: the last third of the record carries 70% of the weight
# blocks before the observed growth leads the share's prior (and the share now is used)
SHARE_MIN_BLOCKS = 3


@dataclass(frozen=True, slots=True)
class GrowthState:
    """How fast the estimated friction actually grew, against how fast the filter's w_b would
    grow it if the valve ran at its steady full-voltage speed all of its usage time.

    Sums over the samples recorded (after the filter has settled): ``growth`` of log b,
    ``exposure`` = sum of w_b omega_ss(b)^2 dt (the log-b growth of steady full-speed motion),
    with per-block ratios (blocks of ``GROWTH_BLOCK_S`` usage) for how much the share wanders.
    """

    growth: float = 0.0  # recency-weighted sums (``update_growth``)
    exposure: float = 0.0
    usage_s: float = 0.0
    total_exposure: float = 0.0  # unweighted
    block_usage_s: float = 0.0
    block_growth: float = 0.0
    block_exposure: float = 0.0
    blocks: int = 0
    block_mean: float = 0.0
    block_m2: float = 0.0
    # the growth's curve: cumulative growth y against cumulative exposure x at every usage
    # sample, as the sums of a least-squares quadratic (``current_share``)
    total_growth: float = 0.0  # unweighted, the y of the latest sample
    fit_n: int = 0
    fit_x: float = 0.0
    fit_xx: float = 0.0
    fit_x3: float = 0.0
    fit_x4: float = 0.0
    fit_y: float = 0.0
    fit_xy: float = 0.0
    fit_xxy: float = 0.0
    fit_yy: float = 0.0

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__slots__}

    @classmethod
    def from_dict(cls, d: dict) -> "GrowthState":
        if d.keys() == _GROWTH_FIELDS:  # every field, as to_dict writes them: no per-key dispatch
            return cls(*[kind(d[name]) for name, kind in _GROWTH_KINDS])
        return cls(**{k: (int(v) if k in ("blocks", "fit_n") else float(v)) for k, v in d.items()})


_GROWTH_FIELDS = frozenset(GrowthState.__slots__)
_GROWTH_KINDS = tuple((name, int if name in ("blocks", "fit_n") else float) for name in GrowthState.__slots__)


@njit(cache=True)
def _growth_pass(dt, g, e, usage0, used, total_e0, total_g0, power, out):
    """One pass over a batch for ``update_growth``: returns the running sums of dt, g and e
    (shape (n,) each, from 0) and fills out (13,) with the recency-weighted growth and exposure,
    the sums of g and e, and the curve's point count and sums (x, x^2, x^3, x^4, y, xy, x^2 y,
    y^2) over the usage samples. Samples before the first usage second (usage0 = 0 and no
    usage yet) add nothing."""
    n = dt.shape[0]
    run_u, run_g, run_e = np.empty(n), np.empty(n), np.empty(n)
    cu = cg = ce = 0.0
    for k in range(13):
        out[k] = 0.0
    for i in range(n):
        cu += dt[i]
        gi, ei = g[i], e[i]
        if usage0 <= 0.0 and cu <= 0.0:
            gi = ei = 0.0
        cg += gi
        ce += ei
        run_u[i], run_g[i], run_e[i] = cu, cg, ce
        ratio = (usage0 + cu) / used
        weight = ratio * ratio if power == 2.0 else ratio**power  # the default power: no pow call
        out[0] += gi * weight
        out[1] += ei * weight
        if dt[i] > 0.0:  # the curve's points: one per usage sample (gaps add none)
            x = total_e0 + ce
            y = total_g0 + cg
            xx = x * x
            out[4] += 1.0
            out[5] += x
            out[6] += xx
            out[7] += xx * x
            out[8] += xx * xx
            out[9] += y
            out[10] += x * y
            out[11] += xx * y
            out[12] += y * y
    out[2], out[3] = cg, ce
    return run_u, run_g, run_e


def update_growth(state: GrowthState, dt_usage_s: np.ndarray, growth: np.ndarray,
                  exposure: np.ndarray) -> GrowthState:
    """Add samples: usage seconds ``dt_usage_s`` (n,), the growth of log b over each and the
    growth steady full-speed motion at the filter's w_b would have given (n,)."""
    dt = np.asarray(dt_usage_s, dtype=np.float64)
    g = np.asarray(growth, dtype=np.float64)
    e = np.asarray(exposure, dtype=np.float64)
    used = state.usage_s + float(np.add.reduce(dt, axis=None))  # dt.sum() less its wrapper
    if not dt.size or used <= 0.0:  # no samples, or no usage time yet: nothing to add
        return state
    # the share drifts as the valve wears (strokes slow down): a sample recorded at usage u
    # weighs (u / U)^RECENCY_POWER at usage U, so old growth fades on a memory that is a fixed
    # share of the record (scale-free), and any split into batches gives the same sums
    sums = np.empty(13)
    run_u, run_g, run_e = _growth_pass(np.ascontiguousarray(dt), np.ascontiguousarray(g), np.ascontiguousarray(e),
                                       state.usage_s, used, state.total_exposure, state.total_growth,
                                       RECENCY_POWER, sums)
    cum_u = state.block_usage_s + run_u
    cum_g = state.block_growth + run_g
    cum_e = state.block_exposure + run_e
    blocks, mean, m2, su, sg, se = _close_blocks(cum_u, cum_g, cum_e, GROWTH_BLOCK_S, state.blocks,
                                                 state.block_mean, state.block_m2)
    keep = (state.usage_s / used) ** RECENCY_POWER
    wg, we, sum_g, sum_e, n, sx, sxx, sx3, sx4, sy, sxy, sxxy, syy = sums.tolist()  # Python floats
    return GrowthState(growth=state.growth * keep + wg, exposure=state.exposure * keep + we,
                       usage_s=used, total_exposure=state.total_exposure + sum_e,
                       block_usage_s=float(cum_u[-1] - su), block_growth=float(cum_g[-1] - sg),
                       block_exposure=float(cum_e[-1] - se), blocks=blocks, block_mean=float(mean),
                       block_m2=float(m2), total_growth=state.total_growth + sum_g, fit_n=state.fit_n + int(n),
                       fit_x=state.fit_x + sx, fit_xx=state.fit_xx + sxx, fit_x3=state.fit_x3 + sx3,
                       fit_x4=state.fit_x4 + sx4, fit_y=state.fit_y + sy, fit_xy=state.fit_xy + sxy,
                       fit_xxy=state.fit_xxy + sxxy, fit_yy=state.fit_yy + syy)


@dataclass(frozen=True, slots=True)
class ShareNow:
    """The growth share at the latest sample and the variance of its logarithm."""

    share: float
    log_var: float


def current_share(state: GrowthState, min_growth: float, independent_s: float) -> ShareNow | None:
    """The growth share where the valve is now: the slope, at the latest sample, of the
    least-squares quadratic of cumulative log-b growth y against cumulative exposure x
    (``GrowthState``), share(x) = c1 + 2 c2 x. None until the friction has grown by
    ``min_growth`` (in log b) over the record, or where the curve does not rise there.

    Its variance is the least-squares one from the curve's residual scatter, the ``fit_n``
    points counted as usage_s / ``independent_s`` independent ones (the friction estimate's
    errors stay correlated over the filter's memory).

    The recency-weighted share of ``growth_share`` averages the recent record; as the valve
    wears the share drifts, and how far this one lies from that average is how far it has moved
    lately.
    """
    n = state.fit_n
    if n < 10 or state.total_growth < min_growth:
        return None
    a = np.array([[n, state.fit_x, state.fit_xx], [state.fit_x, state.fit_xx, state.fit_x3],
                  [state.fit_xx, state.fit_x3, state.fit_x4]])
    rhs = np.array([state.fit_y, state.fit_xy, state.fit_xxy])
    g = np.array([0.0, 1.0, 2.0 * state.total_exposure])
    # both right-hand sides as one (3, 2) array built directly (np.column_stack's Python
    # wrapper cost more than the solve); rhs and g stay contiguous for the products below
    both = np.array([[state.fit_y, 0.0], [state.fit_xy, 1.0], [state.fit_xxy, 2.0 * state.total_exposure]])
    try:
        solved = np.linalg.solve(a, both)  # the coefficients, and a^-1 g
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


@dataclass(frozen=True, slots=True)
class ShareEstimate:
    """Lognormal posterior of a positive share (it may exceed 1): median exp(mu), log std sigma."""

    mean: float
    p05: float
    p95: float
    mu: float
    sigma: float

    def quantile_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """(probabilities, quantiles) at 19 points, to interpolate for many draws at once."""
        return _PPF_GRID, np.exp(self.mu + self.sigma * _PPF_NORMAL_SCORES)


def growth_share(state: GrowthState, fraction: FractionEstimate, friction_log_std: float) -> ShareEstimate:
    """The share of usage time that wears the valve as steady full-speed motion would, with its
    uncertainty: the moving fraction as a prior (log std ``SHARE_PRIOR_LOG_STD``), updated by
    the friction's observed growth over the exposure.

    The observed ratio's log variance has two parts: the error of the friction estimate at both
    ends of the record (``friction_log_std`` each) over the growth seen, and how much the
    per-block ratios wander over the number of blocks.
    """
    mu0 = math.log(max(fraction.mean, 1e-6))
    var0 = SHARE_PRIOR_LOG_STD**2
    mu, var = mu0, var0
    if state.growth > 0.0 and state.exposure > 0.0:
        ratio = state.growth / state.exposure
        var_obs = 2.0 * friction_log_std**2 / state.growth**2
        if state.blocks >= SHARE_MIN_BLOCKS:
            # the blocks' ratios scatter by the friction estimate's error at their ends too; what
            # is left is how much the share itself wanders from block to block
            block_exposure = state.total_exposure * GROWTH_BLOCK_S / state.usage_s
            noise = 2.0 * friction_log_std**2 / block_exposure**2
            wander = max(state.block_m2 / (state.blocks - 1) - noise, 0.0)
            var_obs += wander / state.blocks / ratio**2
        else:
            var_obs += var0 * 4.0  # too few blocks to see the wander: let the prior lead
        prec = 1.0 / var0 + 1.0 / var_obs
        mu = (mu0 / var0 + math.log(ratio) / var_obs) / prec
        var = 1.0 / prec
    return lognormal_share(mu, math.sqrt(var))


def lognormal_share(mu: float, sigma: float) -> ShareEstimate:
    """The share with median exp(mu) and log std sigma."""
    return ShareEstimate(mean=math.exp(mu + 0.5 * sigma * sigma), p05=math.exp(mu + Z05 * sigma),
                         p95=math.exp(mu + Z95 * sigma), mu=mu, sigma=sigma)
