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
from scipy import special

# Until blocks are available, one independent observation of "moving or not" per this many
# seconds of usage is assumed (a few strokes).
PRIOR_CORRELATION_S = 20.0
# probabilities at evenly spaced normal scores: dense in the tails, where RUL percentiles look
_PPF_GRID = special.ndtr(np.linspace(-4.5, 4.5, 19))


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
        return cls(**{k: (int(v) if k == "blocks" else float(v)) for k, v in d.items()})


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
    usage = state.usage_s + float(dt.sum())
    moving_s = state.moving_s + float(mv.sum())
    cum_u = state.block_usage_s + np.cumsum(dt)
    cum_m = state.block_moving_s + np.cumsum(mv)
    blocks, mean, m2 = state.blocks, state.block_mean, state.block_m2
    start_u, start_m = 0.0, 0.0
    # a microsecond of slack so that sums of sample periods land on block boundaries the
    # same way however the samples were batched
    edge = block_s - 1e-6
    while cum_u.size and cum_u[-1] - start_u >= edge:
        idx = int(np.searchsorted(cum_u - start_u, edge))
        bu = cum_u[idx] - start_u
        bm = cum_m[idx] - start_m
        frac = bm / bu
        blocks += 1
        delta = frac - mean
        mean += delta / blocks
        m2 += delta * (frac - mean)
        start_u, start_m = cum_u[idx], cum_m[idx]
    rest_u = (cum_u[-1] - start_u) if cum_u.size else state.block_usage_s
    rest_m = (cum_m[-1] - start_m) if cum_m.size else state.block_moving_s
    return UsageState(usage_s=usage, moving_s=moving_s, block_usage_s=float(rest_u),
                      block_moving_s=float(rest_m), blocks=blocks, block_mean=float(mean),
                      block_m2=float(m2))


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
    q = special.betaincinv(a, b, np.array([0.05, 0.95]))
    return FractionEstimate(mean=a / (a + b), p05=float(q[0]), p95=float(q[1]), a=float(a), b=float(b))
