"""Evaluation harness: run the paper's scenarios, and whole lives of randomly drawn valve
types, through the same ingest/predict path the service uses, and score the predictions
against the simulator's ground truth.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from prognostics import metrics
from prognostics.estimate import ingest_and_predict_many, initial_estimate, predict
from prognostics.family import ValveType, draw_family
from prognostics.simulate import Scenario, Simulation, paper_scenarios, simulate
from prognostics.surrogate import SurrogateFit, fit_surrogate
from prognostics.ukf import FilterTuning
from prognostics.valve import ValveParams

ALPHA = 0.25
WINDOW = (0.25, 0.9)
# errors a life's calibrated band share is simulated on: longer records are thinned evenly to this
# many (an eigendecomposition of their correlation, cubic in the count)
BAND_SHARE_POINTS = 400


@dataclass(frozen=True, slots=True)
class PredictionTrace:
    """Predictions over usage time, arrays of shape (m,)."""

    usage_s: np.ndarray
    rul_mean: np.ndarray
    rul_p05: np.ndarray
    rul_p50: np.ndarray
    rul_p95: np.ndarray
    converged: np.ndarray  # (m,) bool: the prognosis flagged the estimate usable


@dataclass(frozen=True, slots=True)
class ScenarioResult:
    name: str
    simulation: Simulation
    trace: PredictionTrace  # with the learned wear trend (the default predictor)
    paper_trace: PredictionTrace  # constant wear rate, eq. 26 as in the paper
    rul_true: np.ndarray  # (m,) true RUL at each prediction
    usage_s: np.ndarray  # (n,) per-sample usage time, for the estimate traces
    friction: np.ndarray  # (n,) filter mean and std of b and w_b
    friction_std: np.ndarray
    wear_rate: np.ndarray
    wear_rate_std: np.ndarray
    moving_fraction: np.ndarray  # (m,) mean of the f_m posterior at each prediction
    moving_fraction_p05: np.ndarray
    moving_fraction_p95: np.ndarray
    compute_s: float  # ingest + prediction wall time
    metrics: dict


def _window_ratios(trace: PredictionTrace, rul_true: np.ndarray, eol_true: float) -> np.ndarray:
    """``metrics.half_width_ratios`` of a life's predictions inside the scored window."""
    mask = metrics.lambda_window(trace.usage_s, eol_true, *WINDOW)
    return metrics.half_width_ratios(trace.rul_p05[mask], trace.rul_p50[mask], trace.rul_p95[mask], rul_true[mask])


def _score(trace: PredictionTrace, rul_true: np.ndarray, eol_true: float) -> dict:
    mask = metrics.lambda_window(trace.usage_s, eol_true, *WINDOW)
    ok = metrics.within_alpha(trace.rul_mean, rul_true, ALPHA)
    upto = trace.usage_s <= WINDOW[1] * eol_true
    conv = metrics.convergence_time(trace.usage_s[upto], ok[upto])
    steady = metrics.steadiness(trace.usage_s, trace.rul_mean, rul_true)[mask[1:] & mask[:-1]]
    flagged = trace.converged & upto
    flagged_at = float(trace.usage_s[np.flatnonzero(trace.converged)[0]]) if trace.converged.any() else float("inf")
    rel_error = (trace.rul_mean[mask] - rul_true[mask]) / rul_true[mask]
    # each prediction's distance to the truth in half-widths on the truth's side, once for the
    # scale needed and, signed, for how persistent the errors are
    ratios = _window_ratios(trace, rul_true, eol_true)
    errors = (np.sign(rul_true[mask] - trace.rul_p50[mask]) * ratios)[np.isfinite(ratios)]
    return {
        "steadiness90": float(np.percentile(steady, 90)) if steady.size else float("nan"),
        "convergence_fraction": conv / eol_true,
        # what the prognosis's `converged` flag means: the share of flagged predictions (up to
        # 90% of life) inside alpha, and when the flag first went up
        "converged_in_alpha": float(np.mean(ok[flagged])) if flagged.any() else float("nan"),
        "converged_flag_fraction": flagged_at / eol_true,
        "in_alpha": float(np.mean(ok[mask])),
        "coverage90": metrics.interval_coverage(trace.rul_p05[mask], trace.rul_p95[mask], rul_true[mask]),
        # the interval scale this life needed for 90% coverage, and how many independent errors
        # its coverage rests on (docs/envelope.md: why per-life coverage scatters)
        "interval_scale_needed90": metrics.quantile_or_inf(ratios, 0.9),
        "independent_errors": metrics.independent_errors(errors),
        "calibrated_band_share": metrics.calibrated_band_share(errors[::max(1, math.ceil(errors.size / BAND_SHARE_POINTS))]),
        "early_miss90": metrics.early_miss(trace.rul_p05[mask], rul_true[mask]),
        "rel_width90": metrics.relative_width(trace.rul_p05[mask], trace.rul_p95[mask], rul_true[mask]),
        "convergence_s": conv,
        "mean_relative_accuracy": float(np.mean(metrics.relative_accuracy(trace.rul_mean[mask], rul_true[mask]))),
        # the mean RUL's relative error: its median (a bias) and the 90th percentile of its size
        "error_median": float(np.median(rel_error)) if rel_error.size else float("nan"),
        "abs_error90": float(np.percentile(np.abs(rel_error), 90)) if rel_error.size else float("nan"),
        "predictions": int(mask.sum()),
    }


def run_scenario(scenario: Scenario, params: ValveParams, tuning: FilterTuning, surrogate: SurrogateFit, *,
                 seed: int, batch_s: float = 10.0,
                 progress: Callable[[float], None] | None = None) -> ScenarioResult:
    """Simulate ``scenario``, stream it in batches of ``batch_s`` and predict after each batch."""
    sim = simulate(scenario, params, rng=np.random.default_rng(seed))
    if sim.truth.eol_s is None:
        raise ValueError(f"scenario {scenario.name!r} did not reach end of life within its horizon")
    tel = sim.telemetry
    n = tel.t_s.size
    per_batch = max(1, int(round(batch_s / scenario.sample_period_s)))
    est = initial_estimate(params, tuning)
    fr, fr_var, wr, wr_var, us = (np.empty(n) for _ in range(5))
    rows, paper_rows, fm_rows = [], [], []
    compute = 0.0
    for s in range(0, n, per_batch):
        e = min(s + per_batch, n)
        started = time.perf_counter()
        # what the service does with a batch: filter, predict, record the forecast
        (res, prog), = ingest_and_predict_many(
            [(params, tuning, surrogate, est, tel.t_s[s:e], tel.command_ma[s:e], tel.position_deg[s:e])])
        est = res.estimate
        compute += time.perf_counter() - started
        paper = predict(params, tuning, surrogate, est, use_trend=False)
        fr[s:e], fr_var[s:e], wr[s:e], wr_var[s:e] = res.friction, res.friction_var, res.wear_rate, res.wear_rate_var
        us[s:e] = res.usage_time_s
        r, q = prog.rul_s, paper.rul_s
        rows.append((est.usage_time_s, r.mean, r.p05, r.p50, r.p95, prog.converged))
        paper_rows.append((est.usage_time_s, q.mean, q.p05, q.p50, q.p95, prog.converged))
        fm_rows.append((prog.moving_fraction.mean, prog.moving_fraction.p05, prog.moving_fraction.p95))
        if progress is not None:
            progress(e / n)

    def trace(rs: list) -> PredictionTrace:
        a = np.asarray(rs)
        return PredictionTrace(usage_s=a[:, 0], rul_mean=a[:, 1], rul_p05=a[:, 2], rul_p50=a[:, 3], rul_p95=a[:, 4],
                               converged=a[:, 5] > 0.5)

    tr, ptr = trace(rows), trace(paper_rows)
    eol = float(sim.truth.eol_s)
    rul_true = np.maximum(eol - tr.usage_s, 1e-9)
    m = _score(tr, rul_true, eol)
    paper_m = _score(ptr, rul_true, eol)
    m.update({
        "eol_true_s": eol,
        "true_moving_fraction": float(np.mean(sim.truth.moving)),
        "estimated_moving_fraction": float(fm_rows[-1][0]),
        "filter_converged_s": est.converged_usage_s,
        "samples": est.samples,
        "covariance_repairs": est.filter.repairs,
        "final_covariance_min_eigenvalue": float(np.linalg.eigvalsh(est.filter.cov).min()),
        "paper": paper_m,
        "realtime_factor": float(tel.t_s[-1] - tel.t_s[0]) / compute,
    })
    fm = np.asarray(fm_rows)
    return ScenarioResult(name=scenario.name, simulation=sim, trace=tr, paper_trace=ptr, rul_true=rul_true,
                          usage_s=us, friction=fr, friction_std=np.sqrt(np.maximum(fr_var, 0)), wear_rate=wr,
                          wear_rate_std=np.sqrt(np.maximum(wr_var, 0)), moving_fraction=fm[:, 0],
                          moving_fraction_p05=fm[:, 1], moving_fraction_p95=fm[:, 2], compute_s=compute,
                          metrics=m)


@dataclass(frozen=True, slots=True)
class Evaluation:
    results: dict[str, ScenarioResult]
    surrogate: SurrogateFit

    def summary(self) -> dict:
        """The ``valve-health evaluate --json`` object."""
        total_telemetry = sum(float(r.simulation.telemetry.t_s[-1]) for r in self.results.values())
        total_compute = sum(r.compute_s for r in self.results.values())
        return {
            "scenarios": {name: r.metrics for name, r in self.results.items()},
            "surrogate": {"max_rel_error": self.surrogate.max_rel_error,
                          "rms_rel_error": self.surrogate.rms_rel_error,
                          "fit_time_s": self.surrogate.fit_time_s, "success": self.surrogate.success},
            "realtime_factor": total_telemetry / total_compute,
        }


def evaluate(params: ValveParams | None = None, tuning: FilterTuning | None = None, *, seed: int = 1,
             names: list[str] | None = None,
             progress: Callable[[str, float], None] | None = None) -> Evaluation:
    """Run the paper's four scenarios (or ``names`` of them) on ``params``."""
    params = params or ValveParams()
    tuning = tuning or FilterTuning()
    surrogate = fit_surrogate(params)
    scenarios = paper_scenarios(params)
    results = {}
    for i, name in enumerate(names or list(scenarios)):
        cb = (lambda f, name=name: progress(name, f)) if progress is not None else None
        results[name] = run_scenario(scenarios[name], params, tuning, surrogate, seed=seed + i, progress=cb)
    return Evaluation(results=results, surrogate=surrogate)


# figures summarised over a family: (key, which end is the worst)
FAMILY_FIGURES = (("in_alpha", "min"), ("coverage90", "extreme"), ("early_miss90", "max"),
                  ("rel_width90", "max"), ("steadiness90", "max"), ("convergence_fraction", "max"),
                  ("converged_in_alpha", "min"), ("error_median", "size"), ("abs_error90", "max"),
                  ("interval_scale_needed90", "ratio"), ("independent_errors", "min"))
# a type's row: the figures, when the converged flag came up, and what the figures are measured on
_TYPE_KEYS = ("in_alpha", "coverage90", "early_miss90", "rel_width90", "steadiness90", "convergence_fraction",
              "converged_in_alpha", "converged_flag_fraction", "error_median", "abs_error90",
              "interval_scale_needed90", "independent_errors", "calibrated_band_share", "eol_true_s",
              "true_moving_fraction", "estimated_moving_fraction", "realtime_factor")
# a later life's row (``FamilyEvaluation.summary``)
_LATER_KEYS = ("coverage90", "early_miss90", "rel_width90", "in_alpha", "interval_scale_needed90")
# the paper's eq. 26 has no converged flag of its own
_PAPER_KEYS = tuple(k for k, _ in FAMILY_FIGURES if k != "converged_in_alpha")


@dataclass(frozen=True, slots=True)
class LaterLife:
    """A type's life after its first: its prognoses made with the ``lives_interval_scale`` its
    earlier lives set (``metrics.scale_from_lives``), as an operator sets a model's from its
    scorecard."""

    lives_interval_scale: float
    result: ScenarioResult


@dataclass(frozen=True, slots=True)
class FamilyEvaluation:
    """Whole simulated lives of randomly drawn valve types (prognostics.family)."""

    seed: int
    types: list[ValveType]
    results: list[ScenarioResult]  # each type's first life, at the tuning's interval scale
    later: list[list[LaterLife]] = field(default_factory=list)  # per type, lives 2.. (``lives``)

    def summary(self) -> dict:
        """Per type, then the worst and median of every figure (ours and the paper's eq. 26)."""
        rows = []
        for vt, r in zip(self.types, self.results):
            m = r.metrics
            rows.append({**vt.describe(), **{k: m[k] for k in _TYPE_KEYS},
                         "paper": {k: m["paper"][k] for k in _PAPER_KEYS}})
        band = {"types": len(rows), **_band_counts([r["coverage90"] for r in rows]),
                # how many a calibrated forecaster whose errors persist like these would put there
                "calibrated_in_band": float(sum(r["calibrated_band_share"] for r in rows))}
        out = {"seed": self.seed, "types": rows, "worst": _aggregate(rows, worst=True),
               "median": _aggregate(rows, worst=False), "coverage_band": band}
        if any(self.later):
            out["later_lives"] = self._later_summary(rows)
        return out

    def _later_summary(self, rows: list[dict]) -> dict:
        """Over all types' later lives: the band counts and extremes, to set beside the first
        lives' (``coverage_band``); each type's row gets its later lives (scale, coverage,
        early miss, width, in alpha, scale needed)."""
        for row, later in zip(rows, self.later):
            row["later_lives"] = [{"lives_interval_scale": life.lives_interval_scale,
                                   **{k: life.result.metrics[k] for k in _LATER_KEYS}} for life in later]
        lives = [life.result.metrics for later in self.later for life in later]
        cover = [m["coverage90"] for m in lives]
        return {"lives": len(lives), **_band_counts(cover),
                "coverage90_lowest": min(cover), "coverage90_median": float(np.median(cover)),
                "early_miss90_worst": max(m["early_miss90"] for m in lives),
                "rel_width90_median": float(np.median([m["rel_width90"] for m in lives])),
                "in_alpha_worst": min(m["in_alpha"] for m in lives)}


def _band_counts(coverages: list[float]) -> dict:
    """How many of ``coverages`` are inside ``metrics.COVERAGE_BAND``, above it and below it."""
    lo, hi = metrics.COVERAGE_BAND
    return {"in_band": sum(lo <= c <= hi for c in coverages), "above": sum(c > hi for c in coverages),
            "below": sum(c < lo for c in coverages)}


def _aggregate(rows: list[dict], *, worst: bool) -> dict:
    out: dict = {"paper": {}}
    for key, end in FAMILY_FIGURES:
        for target, source in ((out, rows), (out["paper"], [r["paper"] for r in rows])):
            vals = np.array([r[key] for r in source if key in r], dtype=np.float64)
            vals = vals[np.isfinite(vals)] if key != "convergence_fraction" else vals
            if not vals.size:
                continue
            if not worst:
                target[key] = float(np.median(vals))
            elif end == "extreme":  # a coverage is worst where it is furthest from 90%
                target[key] = float(vals[np.argmax(np.abs(vals - 0.9))])
            elif end == "size":  # a bias is worst where it is furthest from 0
                target[key] = float(vals[np.argmax(np.abs(vals))])
            elif end == "ratio":  # a scale is worst where it is furthest from 1, either way
                target[key] = float(vals[np.argmax(np.abs(np.log(np.maximum(vals, 1e-300))))])
            else:
                target[key] = float(vals.min() if end == "min" else vals.max())
    return out


# a later life's seed: the type's first life's plus this per life
LIFE_SEED_STEP = 100_000


def evaluate_family(n: int, seed: int, tuning: FilterTuning | None = None, *, batch_s: float = 60.0,
                    lives: int = 1, progress: Callable[[int, float], None] | None = None) -> FamilyEvaluation:
    """Draw ``n`` valve types of family ``seed`` and run each one's whole life, predicting after
    every ``batch_s`` batch (loggers upload a minute at a time).

    ``lives`` > 1 runs each type again, new units of the same type (the same physics and wear,
    other noise and strokes): life j's prognoses use the ``lives_interval_scale`` its type's
    lives before it set (``metrics.scale_from_lives``). ``progress(k, f)``: the k-th life of
    ``n * lives`` is ``f`` done."""
    if lives < 1:
        raise ValueError(f"lives must be at least 1, was {lives!r}")
    tuning = tuning or FilterTuning()
    types = draw_family(n, seed)
    results, later = [], []
    for i, vt in enumerate(types):
        surrogate = fit_surrogate(vt.params)
        ended: list[tuple[float, np.ndarray]] = []
        scale = tuning.lives_interval_scale
        type_later = []
        for j in range(lives):
            cb = (lambda f, k=i * lives + j: progress(k, f)) if progress is not None else None
            life_tuning = tuning if j == 0 else replace(tuning, lives_interval_scale=scale)
            result = run_scenario(vt.scenario, vt.params, life_tuning, surrogate,
                                  seed=seed * 1000 + i + LIFE_SEED_STEP * j, batch_s=batch_s, progress=cb)
            if j == 0:
                results.append(result)
            else:
                type_later.append(LaterLife(lives_interval_scale=scale, result=result))
            ended.append((life_tuning.lives_interval_scale,
                          _window_ratios(result.trace, result.rul_true, result.metrics["eol_true_s"])))
            scale = metrics.scale_from_lives(ended) or scale
        later.append(type_later)
    return FamilyEvaluation(seed=seed, types=types, results=results, later=later if lives > 1 else [])
