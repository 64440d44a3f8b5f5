"""Load (or, after a fresh install, compile) every compiled kernel before real work arrives.

The kernels are cached on disk by numba: the first run after installing compiles them (about
25 s on two cores), later runs load them in well under a second.
"""

from __future__ import annotations

import time

import numpy as np

from prognostics.estimate import ingest, initial_estimate, predict
from prognostics.simulate import Scenario, simulate
from prognostics.surrogate import fit_surrogate
from prognostics.ukf import FilterTuning
from prognostics.valve import ValveParams


def warm_up() -> float:
    """Run simulation, filter, surrogate fit and prediction once on a tiny case; returns seconds."""
    started = time.perf_counter()
    params, tuning = ValveParams(), FilterTuning()
    tel = simulate(Scenario("warm-up", 1e-3, 1e-5, 0.8, duration_s=5.0), params,
                   rng=np.random.default_rng(0)).telemetry
    fit = fit_surrogate(params, n_friction=4, n_wear=2)
    est = ingest(params, tuning, initial_estimate(params, tuning), tel.t_s, tel.command_ma, tel.position_deg).estimate
    predict(params, tuning, fit, est)
    predict(params, tuning, None, est)
    return time.perf_counter() - started
