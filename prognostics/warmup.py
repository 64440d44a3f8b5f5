"""Load (or, after a fresh install, compile) every compiled kernel before real work arrives.

The kernels are cached on disk by numba: the first run after installing compiles them (about
25 s on two cores), later runs load them in well under a second.
"""

from __future__ import annotations

import time

import numpy as np

from prognostics.estimate import ingest, initial_estimate, predict
from prognostics.rul import WearTrend
from prognostics.simulate import Scenario, simulate
from prognostics.surrogate import fit_surrogate
from prognostics.ukf import FilterTuning
from prognostics.usage import GrowthState, update_growth
from prognostics.valve import ValveParams


def warm_up() -> float:
    """Run simulation, filter, surrogate fit and prediction once on a tiny case, then the kernels
    only a converged valve's batches reach; returns seconds."""
    started = time.perf_counter()
    params, tuning = ValveParams(), FilterTuning()
    tel = simulate(Scenario("warm-up", 1e-3, 1e-5, 0.8, duration_s=5.0), params,
                   rng=np.random.default_rng(0)).telemetry
    fit = fit_surrogate(params, n_friction=4, n_wear=2)
    est = ingest(params, tuning, initial_estimate(params, tuning), tel.t_s, tel.command_ma, tel.position_deg).estimate
    predict(params, tuning, fit, est)
    predict(params, tuning, None, est)
    _warm_tracking_kernels()
    return time.perf_counter() - started


def _warm_tracking_kernels() -> None:
    """The growth sums (``update_growth``) and the wear rate's profile ahead (``WearTrend.profile``),
    which the tiny case never converges far enough to reach; without them the first tracking
    batches of a process each wait for a kernel load (5-10 ms each). Called through the functions
    ``ingest`` and ``predict`` call, with the argument types they pass, so the signatures loaded
    are theirs."""
    update_growth(GrowthState(), np.full(3, 0.1), np.full(3, 1e-6), np.full(3, 1e-6))
    log_b = np.linspace(0.0, 0.3, 40)
    trend = WearTrend().add(np.exp(log_b), 1e-3 * (1.0 + log_b), 0.0)
    trend.profile(float(np.exp(log_b[-1])), 1e-4, 0.5)
