"""One valve's estimate as a value, and the two operations the service runs on it:
``ingest`` (filter a batch of telemetry) and ``predict`` (RUL/EOL from the estimate).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace

import numpy as np

from prognostics.calibration import ForecastRecord, GrowthRecord, checked_factor, forecast_spread_s
from prognostics.errors import TelemetryError
from prognostics.rul import RulDistribution, Summary, WearTrend, rul_distribution, stroke_time_s
from prognostics.strokes import StrokeState, friction_correction, update_strokes
from prognostics.surrogate import SurrogateFit
from prognostics.ukf import FilterState, FilterTuning, initial_filter_state, run_filter
from prognostics.usage import (
    FractionEstimate,
    GrowthState,
    SHARE_MIN_BLOCKS,
    ShareEstimate,
    UsageState,
    current_share,
    growth_share,
    lognormal_share,
    moving_fraction,
    update_growth,
    update_usage,
)
from prognostics.valve import FULL_STROKE_RAD, ValveParams, command_to_setpoint_rad


@dataclass(frozen=True, slots=True)
class ValveEstimate:
    """Everything the service persists per valve between batches."""

    filter: FilterState
    usage: UsageState = field(default_factory=UsageState)
    # the friction's observed growth against steady full-speed motion's (prognostics.usage)
    growth: GrowthState = field(default_factory=GrowthState)
    trend: WearTrend = field(default_factory=WearTrend)
    # full-voltage runs: the friction their steady speed gives against the filter's (prognostics.strokes)
    strokes: StrokeState = field(default_factory=StrokeState)
    # past tracking forecasts: how far they were revised calibrates the intervals (prognostics.calibration)
    forecasts: ForecastRecord = field(default_factory=ForecastRecord)
    # the friction the runs measured against the growth past tracking prognoses predicted
    # (prognostics.calibration)
    growth_record: GrowthRecord = field(default_factory=GrowthRecord)
    last_t: float | None = None
    last_command_ma: float | None = None
    samples: int = 0
    converged_usage_s: float | None = None
    reacquisitions: int = 0

    @property
    def usage_time_s(self) -> float:
        return self.usage.usage_s

    def to_dict(self) -> dict:
        return {"filter": self.filter.to_dict(), "usage": self.usage.to_dict(),
                "growth": self.growth.to_dict(), "trend": self.trend.to_dict(), "strokes": self.strokes.to_dict(),
                "forecasts": self.forecasts.to_dict(), "growth_record": self.growth_record.to_dict(),
                "last_t": self.last_t,
                "last_command_ma": self.last_command_ma, "samples": self.samples,
                "converged_usage_s": self.converged_usage_s, "reacquisitions": self.reacquisitions}

    @classmethod
    def from_dict(cls, d: dict) -> "ValveEstimate":
        # estimates stored before the growth was tracked start recording it now
        growth = GrowthState.from_dict(d["growth"]) if "growth" in d else GrowthState()
        strokes = StrokeState.from_dict(d["strokes"]) if "strokes" in d else StrokeState()
        forecasts = ForecastRecord.from_dict(d["forecasts"]) if "forecasts" in d else ForecastRecord()
        growth_record = GrowthRecord.from_dict(d["growth_record"]) if "growth_record" in d else GrowthRecord()
        return cls(filter=FilterState.from_dict(d["filter"]), usage=UsageState.from_dict(d["usage"]), growth=growth,
                   trend=WearTrend.from_dict(d["trend"]), strokes=strokes, forecasts=forecasts,
                   growth_record=growth_record, last_t=None if d["last_t"] is None else float(d["last_t"]),
                   last_command_ma=None if d["last_command_ma"] is None else float(d["last_command_ma"]),
                   samples=int(d["samples"]),
                   converged_usage_s=None if d["converged_usage_s"] is None else float(d["converged_usage_s"]),
                   reacquisitions=int(d["reacquisitions"]))


def initial_estimate(params: ValveParams, tuning: FilterTuning, *, friction: float | None = None,
                     wear_rate: float | None = None) -> ValveEstimate:
    """The estimate of a valve that has sent nothing yet; ``friction`` and ``wear_rate`` as in
    ``initial_filter_state`` (default: the model's nominal friction, the tuning's prior wear rate)."""
    return ValveEstimate(filter=initial_filter_state(params, tuning, friction=friction, wear_rate=wear_rate))


@dataclass(frozen=True, slots=True)
class IngestResult:
    """The new estimate and per-sample filter outputs, arrays of shape (n,)."""

    estimate: ValveEstimate
    omega_rad_s: np.ndarray
    friction: np.ndarray
    wear_rate: np.ndarray
    friction_var: np.ndarray
    wear_rate_var: np.ndarray
    usage_dt_s: np.ndarray  # usage time ending at each sample (0 after a gap)
    usage_time_s: np.ndarray  # cumulative usage time at each sample


def _as_samples(name: str, values, n: int | None) -> np.ndarray:
    """``values`` as a float64 array of ``n`` samples (any number where None), every one finite."""
    a = _checked_samples(name, values, n)
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise TelemetryError(f"{name}[{bad[0]}] must be finite, was {float(a[bad[0]])!r}", field=name,
                             value=float(a[bad[0]]))
    return a


@dataclass(slots=True)
class _Work:
    """One batch on its way through the filter: inputs, kernel scratch and outputs."""

    params: ValveParams
    tuning: FilterTuning
    estimate: ValveEstimate
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    theta_d: np.ndarray
    x: np.ndarray
    p: np.ndarray
    t_prev: float
    u_prev: float
    out: tuple[np.ndarray, ...]  # omega, b, log w, pbb, pll, dt, moving time
    kernel: tuple = ()  # log_rho, converged, repairs, reacquisitions


def _checked_samples(name: str, values, n: int | None) -> np.ndarray:
    """``values`` as a one-dimensional float64 array of ``n`` samples (any number where None): the
    form of arrays the caller has already found finite, and ``_as_samples``' first step."""
    a = np.ascontiguousarray(values, dtype=np.float64)
    if a.ndim != 1:
        raise TelemetryError(f"{name} must be one-dimensional, had shape {a.shape}", field=name, value=a.shape)
    if n is not None and a.size != n:
        raise TelemetryError(f"{name} has {a.size} samples, t_s has {n}", field=name, value=a.size)
    return a


def _prepare(params: ValveParams, tuning: FilterTuning, estimate: ValveEstimate, t_s, command_ma,
             position_deg, *, checked: bool = False) -> _Work:
    tuning = tuning.resolve(params)
    samples = _checked_samples if checked else _as_samples
    t = samples("t_s", t_s, None)
    if t.size == 0:
        raise TelemetryError("a batch needs at least one sample, had 0", field="t_s", value=0)
    u = samples("command_ma", command_ma, t.size)
    y = samples("position_deg", position_deg, t.size)
    if not checked:
        steps = np.diff(t)
        if steps.size and not np.all(steps > 0):
            i = int(np.flatnonzero(~(steps > 0))[0]) + 1
            raise TelemetryError(
                f"t_s must be strictly increasing, t_s[{i}]={float(t[i])!r} follows {float(t[i - 1])!r}",
                field="t_s", value=float(t[i]))
    if estimate.last_t is not None and not t[0] > estimate.last_t:
        raise TelemetryError(f"t_s[0]={float(t[0])!r} is not after the last accepted sample {estimate.last_t!r}",
                             field="t_s", value=float(t[0]))
    theta_d = np.clip(command_to_setpoint_rad(u), 0.0, FULL_STROKE_RAD)
    u_prev = theta_d[0] if estimate.last_command_ma is None else float(
        np.clip(command_to_setpoint_rad(estimate.last_command_ma), 0.0, FULL_STROKE_RAD))
    n = t.size
    return _Work(params=params, tuning=tuning, estimate=estimate, t=t, u=u, y=y, theta_d=theta_d,
                 x=estimate.filter.mean.copy(), p=estimate.filter.cov.copy(),
                 t_prev=math.nan if estimate.last_t is None else estimate.last_t, u_prev=float(u_prev),
                 out=tuple(np.empty(n) for _ in range(7)))


def _filter(work: _Work) -> _Work:
    """The compiled loop (it releases the GIL, so several can run on several cores)."""
    fs, params, tuning = work.estimate.filter, work.params, work.tuning
    lam, wm, wc = tuning.weights()
    work.kernel = run_filter(
        work.x, work.p, fs.log_wear_noise, fs.converged, work.t_prev, work.u_prev, work.t, work.theta_d, work.y,
        params.model_vector(), tuning.tuning_vector(params.position_noise**2), lam, wm, wc, *work.out)
    return work


def _finish(work: _Work) -> IngestResult:
    params, tuning, estimate, fs = work.params, work.tuning, work.estimate, work.estimate.filter
    omega, b, log_w, pbb, pll, dt, moving_s = work.out
    log_rho, converged, repairs, reacq = work.kernel
    w = np.exp(log_w)
    pww = w * w * pll  # first order in the spread of log w_b
    n = work.t.size
    # np.add.accumulate is what np.cumsum runs, less its Python wrapper (1.5 us a call)
    cum_usage = estimate.usage.usage_s + np.add.accumulate(dt)
    # f_m counts the model trajectory's moving time per substep: counting moving samples
    # misses strokes shorter than the sample period (a 0.5 s logger sees most of them as one)
    usage = update_usage(estimate.usage, dt, moving_s, tuning.moving_block_s)

    converged_usage_s = estimate.converged_usage_s
    if converged and converged_usage_s is None:
        spread = np.sqrt(np.maximum(pll, 0.0))
        hit = np.flatnonzero(spread <= tuning.target_spread_initial)
        converged_usage_s = float(cum_usage[hit[0] if hit.size else n - 1])
    trend = estimate.trend
    growth = estimate.growth
    if converged:
        # one trend point per trend_interval_s of usage, once the filter has settled
        seg = np.flatnonzero(cum_usage >= converged_usage_s + tuning.trend_warmup_s)
        if seg.size:
            dt_seg = dt[seg]  # one gather for the four uses below
            acc = trend.pending_s + np.add.accumulate(dt_seg)
            ticks = np.floor(acc / tuning.trend_interval_s)
            # a point where the tick count rises (ticks[-1] = 0 before the first); a - b > 0 is
            # a > b for these finite counts, without the diff's concatenated copy
            rises = np.empty(ticks.size, dtype=bool)
            rises[0] = ticks[0] > 0.0
            np.greater(ticks[1:], ticks[:-1], out=rises[1:])
            pick = seg[rises]
            pending = float(acc[-1] - ticks[-1] * tuning.trend_interval_s)
            trend = trend.add(b[pick], w[pick], pending)
            # the friction's growth over each sample against steady full-speed motion's
            log_b = np.log(np.maximum(b, 1e-300))
            step = np.empty(n)  # np.diff of ln b with the batch's starting estimate before it
            step[0] = log_b[0] - math.log(max(float(fs.mean[2]), 1e-300))
            np.subtract(log_b[1:], log_b[:-1], out=step[1:])
            speed = params.steady_speed(b[seg])
            growth = update_growth(growth, dt_seg, step[seg], w[seg] * speed * speed * dt_seg)

    strokes = update_strokes(estimate.strokes, params, work.u_prev, work.t, work.theta_d, work.y, cum_usage, dt)
    new = ValveEstimate(
        filter=FilterState(mean=work.x, cov=work.p, log_wear_noise=float(log_rho), converged=bool(converged),
                           repairs=fs.repairs + int(repairs)),
        usage=usage, growth=growth, trend=trend, strokes=strokes, forecasts=estimate.forecasts,
        growth_record=estimate.growth_record, last_t=float(work.t[-1]), last_command_ma=float(work.u[-1]),
        samples=estimate.samples + n, converged_usage_s=converged_usage_s,
        reacquisitions=estimate.reacquisitions + int(reacq))
    return IngestResult(estimate=new, omega_rad_s=omega, friction=b, wear_rate=w, friction_var=pbb,
                        wear_rate_var=pww, usage_dt_s=dt, usage_time_s=cum_usage)


def ingest(params: ValveParams, tuning: FilterTuning, estimate: ValveEstimate, t_s, command_ma,
           position_deg) -> IngestResult:
    """Filter a batch of telemetry (t_s strictly increasing, after ``estimate.last_t``).

    Pure: the inputs are not modified. Gaps longer than ``tuning.gap_s`` are not usage time;
    after one the filter re-acquires position and speed and keeps the damage estimate.
    """
    return _finish(_filter(_prepare(params, tuning, estimate, t_s, command_ma, position_deg)))


# shares the works are split into for an executor (one per core)
_PARTS = max(1, os.cpu_count() or 1)
# below this many samples in all, handing the loops to threads costs more than it saves
_PARALLEL_MIN_SAMPLES = 20_000


def _each(fn, works: list[_Work], executor: Executor | None) -> list:
    """``[fn(w) for w in works]``, spread over ``executor`` (if any) when the batches are large
    enough in all: one contiguous share of the works per core (one hand-off per share, not per
    batch; GIL hand-offs cost more than a small batch's Python work)."""
    if executor is None or len(works) < 2 or sum(wk.t.size for wk in works) < _PARALLEL_MIN_SAMPLES:
        return [fn(wk) for wk in works]
    bounds = np.linspace(0, len(works), _PARTS + 1).astype(int)
    parts = executor.map(lambda k: [fn(works[i]) for i in range(bounds[k], bounds[k + 1])], range(_PARTS))
    return [r for part in parts for r in part]


def ingest_many(batches: Sequence[tuple[ValveParams, FilterTuning, ValveEstimate, np.ndarray, np.ndarray,
                                        np.ndarray]], *, executor: Executor | None = None) -> list[IngestResult]:
    """``ingest`` for batches of *different* valves, the compiled loops spread over ``executor``'s
    threads (the caller owns it; serial when None).

    Each item is (params, tuning, estimate, t_s, command_ma, position_deg); the results are in
    the same order and equal ``ingest`` of each item. Validation errors are raised before any
    filtering starts.
    """
    works = [_prepare(*item) for item in batches]
    return _each(lambda wk: _finish(_filter(wk)), works, executor)


def ingest_and_predict_many(
        items: Sequence[tuple[ValveParams, FilterTuning, SurrogateFit | None, ValveEstimate, np.ndarray,
                              np.ndarray, np.ndarray]],
        *, executor: Executor | None = None, checked: bool = False) -> list[tuple[IngestResult, Prognosis]]:
    """``ingest`` then ``predict`` for batches of *different* valves (what the service does with
    every batch), each valve's filter loop and RUL draws on one thread of ``executor`` (the
    caller owns it; serial when None), so the compiled parts of both run on all cores while
    another thread does its Python work.

    Each item is (params, tuning, surrogate, estimate, t_s, command_ma, position_deg); results
    are (ingest result, prognosis of its new estimate), in order; the result's estimate has the
    prognosis in its forecast record (``record_forecast``). Validation errors are raised
    before any filtering starts.

    ``checked``: the caller has validated every item's arrays already (finite, t strictly
    increasing), as the service's request parser does; they are then not scanned again
    (~20 us a batch). Shapes, lengths and the start after ``estimate.last_t`` are checked
    either way.
    """
    works = [_prepare(p, tu, est, t, u, y, checked=checked) for p, tu, _, est, t, u, y in items]
    surrogates = {id(wk): item[2] for wk, item in zip(works, items)}

    def one(wk: _Work) -> tuple[IngestResult, Prognosis]:
        result = _finish(_filter(wk))
        prognosis = predict(wk.params, wk.tuning, surrogates[id(wk)], result.estimate)
        return replace(result, estimate=record_forecast(result.estimate, prognosis)), prognosis

    return _each(one, works, executor)


@dataclass(frozen=True, slots=True)
class Prognosis:
    """What the service reports for one valve."""

    samples: int
    usage_time_s: float
    last_t: float | None
    friction_mean: float
    friction_std: float
    wear_rate_mean: float
    wear_rate_std: float
    moving_fraction: FractionEstimate
    # what rul_full_motion_s is divided by (eq. 20): the growth share once the filter has
    # converged (``prognostics.usage.growth_share``), the moving fraction before
    motion_share: FractionEstimate | ShareEstimate
    steady_speed_mean: float
    steady_speed_std: float
    stroke_time_s: float
    max_stroke_time_s: float
    rul_s: Summary
    rul_full_motion_s: Summary
    eol_usage_s: Summary
    converged: bool  # the prediction comes from the wear trend: the estimate is usable
    converged_usage_s: float | None  # usage time at which the filter's w_b spread reached 50%
    status: str  # no_data | learning | tracking | end_of_life
    in_domain: bool
    unbounded_fraction: float
    trend_slope: float
    # what this valve's records scaled a tracking prognosis's spreads by: the forecast record's
    # factor, widened by the growth check (1 otherwise; ``prognostics.calibration``)
    interval_factor: float = 1.0
    # the model's factor from its ended lives on the same spreads (``FilterTuning``), 1 unless
    # tracking
    lives_interval_scale: float = 1.0
    # what the growth record keeps of this prognosis (``prognostics.calibration.GrowthRecord``):
    # ln b_l from the full-voltage runs, its variance, and the growth rate of ln b predicted now
    # (1/s of usage); None unless tracking from the runs' friction
    growth_check_point: tuple[float, float, float] | None = None
    # ln(observed / predicted growth of the friction) over the latest half of the record, which
    # widened interval_factor where it exceeds its noise (None before there is a check)
    growth_log_ratio: float | None = None


def _friction_log_std(fs: FilterState) -> float:
    """The filter's relative std of b (its std of log b to first order)."""
    return math.sqrt(max(float(fs.cov[2, 2]), 0.0)) / max(float(fs.mean[2]), 1e-300)


def _set_variance(cov: np.ndarray, i: int, var: float) -> None:
    """Rescale row and column i of a covariance so that cov[i, i] = var, keeping correlations."""
    if cov[i, i] > 0:
        scale = math.sqrt(var / cov[i, i])
        if cov.shape == (2, 2):
            # the prediction's (b, log w_b): the same products element by element, without
            # two slice views and in-place ufunc calls (the diagonal is scaled twice, as by both)
            j = 1 - i
            cov[i, i] = float(cov[i, i]) * scale * scale
            cov[i, j] = float(cov[i, j]) * scale
            cov[j, i] = float(cov[j, i]) * scale
            return
        cov[i, :] *= scale
        cov[:, i] *= scale
    else:
        cov[i, i] = var


def wear_memory_s(fs: FilterState, tuning: FilterTuning) -> float:
    """Usage time over which the filter's w_b estimate stays correlated: the time its
    controlled spread takes to build up from the random walk's noise (spread^2 / rho^2)."""
    rho2 = math.exp(2.0 * fs.log_wear_noise)
    return tuning.target_spread_final**2 / max(rho2, 1e-300)


def prediction_covariance(params: ValveParams, fs: FilterState, trend: WearTrend, slope: float,
                          tuning: FilterTuning, *, share_measured: bool = False) -> np.ndarray:
    """Covariance of (b, log w_b) for prediction, (2, 2).

    Variance control holds w_b's spread at a set relative level to keep the filter tracking;
    that level is a tuning choice, not a measured uncertainty. Once the trend has enough
    history, w_b's variance is narrowed to how much the estimate actually wanders about the
    trend line, keeping the filter's correlation; the trend's uncertain slope adds its effect
    over the rest of the life.

    ``share_measured``: the RUL is divided by a growth share measured against the filter's own
    w_b (``prognostics.usage.growth_share``: observed growth over the growth the filter's rate
    would give). A rate too high by some factor makes that share low by the same factor, and
    the prediction depends on their product, so the level of the rate adds nothing the share's
    spread does not already hold; only the slope's error, which moves the rate ahead of where
    the growth was seen, stays.

    Floors guard against a spread of zero: ``min_wear_rel_std`` on w_b, ``min_friction_rel_std``
    on b (the full-voltage runs add their own measured spread to b's, ``predict``).
    """
    cov = fs.cov[2:4, 2:4].copy()
    var_b = (tuning.min_friction_rel_std * fs.mean[2]) ** 2
    if cov[0, 0] < var_b:
        _set_variance(cov, 0, var_b)
    resid = trend.residual_wear_var(slope)
    if resid is not None:
        # The trend line averages the filter's wander over its history: its error shrinks with
        # the number of independent stretches in it, the history's usage span over the
        # filter's memory for w_b.
        independent = max(trend.n * tuning.trend_interval_s / wear_memory_s(fs, tuning), 1.0)
        # the filter carries log w_b: a relative variance of w_b is a variance of log w_b
        level = 0.0 if share_measured else resid / fs.wear_rate**2 / independent
        var_log_w = max(level, tuning.min_wear_rel_std**2)
        # the trend's slope is uncertain too: its error moves the mean rate over the rest of
        # the life by half its effect at EOL
        slope_var = trend.slope_var(resid, independent)
        if slope_var is not None and slope != 0.0:
            reach = 0.5 * math.log(max(params.eol_friction / fs.mean[2], 1.0)) / fs.wear_rate
            var_log_w += slope_var * reach * reach
        if var_log_w < cov[1, 1]:
            _set_variance(cov, 1, var_log_w)
    return cov


def predict(params: ValveParams, tuning: FilterTuning, surrogate: SurrogateFit | None,
            estimate: ValveEstimate, *, use_trend: bool = True,
            draws: tuple[np.ndarray, np.ndarray] | None = None) -> Prognosis:
    """RUL/EOL of one valve from its estimate (constant work per call).

    ``use_trend=False`` gives the paper's prediction: the filter's latest w_b and covariance,
    constant wear rate (eq. 26), RUL at full motion divided by the moving fraction (eq. 20).

    The default divides by the growth share instead (``prognostics.usage.growth_share``):
    eq. 26 integrates wear at the steady full-voltage speed, while real usage accelerates,
    creeps through small moves and brakes, and the filter's w_b absorbs part of what its
    lumped model misses. How fast the estimated friction actually grew per usage second, over
    the growth steady full-speed motion at the filter's w_b would give, is the share that
    turns eq. 26's RUL at full motion into usage time whatever the stroke pattern and the
    logger's sample period; the moving fraction is its prior until that growth has been seen.
    Once the friction has grown by ``trend_min_span`` of its way in ln b and the growth record
    has ``SHARE_MIN_BLOCKS`` blocks, the share leans to the one where the valve is now
    (``prognostics.usage.current_share``) as far as that one is sure.
    """
    fs = estimate.filter
    eol_friction = params.eol_friction  # a compiled call per read: read once
    fraction = moving_fraction(estimate.usage, tuning.moving_block_s)
    slope = estimate.trend.slope(params, tuning.trend_min_span) if use_trend else 0.0
    mean_bw = fs.mean[2:4].copy()
    b_mean = float(fs.mean[2])
    rate = estimate.trend.rate_at(b_mean, slope) if fs.converged else None
    use_trend_line = rate is not None and rate > 0
    share: FractionEstimate | ShareEstimate = fraction
    share_measured = False
    if use_trend and use_trend_line:
        share = growth_share(estimate.growth, fraction, _friction_log_std(fs))
        g = estimate.growth
        share_measured = g.growth > 0.0 and g.exposure > 0.0
        now = (current_share(g, tuning.trend_min_span * math.log(eol_friction / params.friction),
                             wear_memory_s(fs, tuning))
               if g.blocks >= SHARE_MIN_BLOCKS and share_measured else None)
        if now is not None:
            # the share rises as a valve slows and the recency-weighted one lags it: the median
            # leans to the share where the valve is now as far as that one is sure, and how far
            # it lies from the recent average (how far the share moved lately) joins the spread
            # as a model error of this valve's own
            prior_var, now_var = share.sigma**2, max(now.log_var, 1e-12)
            mu = (share.mu / prior_var + math.log(now.share) / now_var) / (1.0 / prior_var + 1.0 / now_var)
            moved = math.log(now.share * g.exposure / g.growth)
            share = lognormal_share(mu, math.hypot(share.sigma, moved))
        mean_bw[1] = math.log(rate)
    # the paper's prediction draws from the filter's own covariance
    cov_bw = (prediction_covariance(params, fs, estimate.trend, slope, tuning, share_measured=share_measured)
              if use_trend else fs.cov[2:4, 2:4])
    correction = (friction_correction(estimate.strokes, b_mean, estimate.usage_time_s)
                  if use_trend and use_trend_line else None)
    if correction is not None:
        # the friction full-voltage runs give: eq. 18 is exact at steady speed, the lumped
        # model's transients are not once the resistance has grown
        mean_bw[0] = b_mean * math.exp(correction.log_ratio)
        _set_variance(cov_bw, 0, cov_bw[0, 0] + correction.log_ratio_var * mean_bw[0] ** 2)
    profile = None
    interval_factor = lives_interval_scale = 1.0
    check_point: tuple[float, float, float] | None = None
    growth_log_ratio: float | None = None
    if use_trend and use_trend_line:
        # the spreads above each count their error at its plausible size and as if independent
        # of the others; a tracking prognosis scales them all by what was realized against the
        # simulator's truth (``interval_scale``), by how far this valve's own forecasts were
        # revised against their spreads, and by how far its friction grew away from what its
        # prognoses predicted (``prognostics.calibration``), and by what the model's ended
        # lives set (``lives_interval_scale``)
        check = estimate.growth_record.check() if correction is not None else None
        growth_log_ratio = None if check is None else check.log_ratio
        interval_factor = checked_factor(estimate.forecasts.factor(), check, estimate.forecasts.relative_spread(),
                                         tuning.interval_scale)
        lives_interval_scale = tuning.lives_interval_scale
        scale = tuning.interval_scale * interval_factor * lives_interval_scale
        cov_bw *= scale * scale
        if isinstance(share, ShareEstimate):
            if correction is not None:
                # what the growth record checks next: the friction's growth rate predicted now
                speed_now = params.steady_speed_one(mean_bw[0])
                check_point = (math.log(mean_bw[0]), correction.log_ratio_var,
                               math.exp(share.mu) * rate * speed_now * speed_now)
            share = lognormal_share(share.mu, scale * share.sigma)
        # the rate's path ahead, out past the lowest friction drawn (8 standard deviations)
        b_low = mean_bw[0] - 8.0 * math.sqrt(max(float(cov_bw[0, 0]), 0.0))
        if 0.0 < b_low < eol_friction:
            profile = estimate.trend.profile(b_mean, slope, math.log(eol_friction / b_low), rate=rate)
    dist: RulDistribution = rul_distribution(
        params, surrogate, mean_bw, cov_bw, share, estimate.usage_time_s,
        trend_slope=slope, profile=profile, rul_cap_s=tuning.rul_cap_s, draws=draws)
    # the estimate is usable once the prediction's wear rate comes from the trend line (the
    # filter has converged and its history is long enough); before that it is served, flagged
    usable = use_trend_line
    if estimate.samples == 0:
        status = "no_data"
    elif b_mean >= eol_friction:
        status = "end_of_life"
    elif not usable:
        status = "learning"
    else:
        status = "tracking"
    speed = params.steady_speed_one(b_mean)
    return Prognosis(
        samples=estimate.samples, usage_time_s=estimate.usage_time_s, last_t=estimate.last_t,
        friction_mean=b_mean, friction_std=float(math.sqrt(max(fs.cov[2, 2], 0.0))),
        wear_rate_mean=fs.wear_rate, wear_rate_std=fs.wear_rate_std,
        moving_fraction=fraction, motion_share=share, steady_speed_mean=dist.steady_speed_mean,
        steady_speed_std=dist.steady_speed_std, stroke_time_s=stroke_time_s(params, speed),
        max_stroke_time_s=params.max_stroke_time_s, rul_s=dist.rul_s,
        rul_full_motion_s=dist.rul_full_motion_s, eol_usage_s=dist.eol_usage_s,
        converged=usable, converged_usage_s=estimate.converged_usage_s, status=status,
        in_domain=dist.in_domain_fraction >= 0.99 if surrogate is not None else False,
        unbounded_fraction=dist.unbounded_fraction, trend_slope=slope, interval_factor=interval_factor,
        lives_interval_scale=lives_interval_scale,
        growth_check_point=check_point, growth_log_ratio=growth_log_ratio)


def record_forecast(estimate: ValveEstimate, prognosis: Prognosis) -> ValveEstimate:
    """``estimate`` with ``prognosis`` (its own, from ``predict``) in its forecast record, when it
    is a tracking forecast every draw of which reaches end of life, and in its growth record
    when it predicted the friction's growth from the runs' friction; unchanged otherwise.

    The records calibrate later prognoses' intervals (``prognostics.calibration``), so a
    prediction depends on the prognoses made before it: the service records the prognosis of
    every accepted batch, and the evaluation does the same."""
    if prognosis.status != "tracking":
        return estimate
    u = estimate.usage_time_s
    out = estimate
    if prognosis.growth_check_point is not None:
        out = replace(out, growth_record=out.growth_record.add(u, *prognosis.growth_check_point))
    r = prognosis.rul_s
    if prognosis.unbounded_fraction > 0 or not (math.isfinite(r.p05) and math.isfinite(r.p95) and r.p95 > r.p05):
        return out
    # before the valve's factor and the lives' scale: the record measures the model's spreads
    spread = forecast_spread_s(r.p05, r.p95) / (prognosis.interval_factor * prognosis.lives_interval_scale)
    return replace(out, forecasts=out.forecasts.add(u, u + r.p50, spread))
