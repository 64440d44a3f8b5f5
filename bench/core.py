"""Core filter throughput: the compiled batch filter against filterpy's UnscentedKalmanFilter
on the same lumped model, sigma points, substeps and telemetry."""

from __future__ import annotations

import time

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from prognostics import FilterTuning, ValveParams, ingest, initial_estimate
from prognostics.simulate import Scenario, Telemetry, simulate
from prognostics.ukf import N_STATE, initial_filter_state
from prognostics.valve import DEG_PER_RAD, command_to_setpoint_rad, lumped_transition, substeps_for


def telemetry(seconds: float, seed: int = 1) -> Telemetry:
    sim = simulate(Scenario("bench", 1e-3, 1e-5, 0.75, duration_s=seconds), ValveParams(),
                   rng=np.random.default_rng(seed))
    return sim.telemetry


def reference_steps_per_s(tel: Telemetry, params: ValveParams, tuning: FilterTuning, steps: int,
                          repeats: int = 3) -> float:
    """filterpy 1.4.5's UKF loop: one Python call of the compiled transition per sigma point."""
    model = params.model_vector()
    dt = float(tel.t_s[1] - tel.t_s[0])
    n_sub = substeps_for(dt, tuning.max_substep_s)
    theta_d = command_to_setpoint_rad(tel.command_ma)
    holder = [0.0]
    out = np.empty(N_STATE)

    def fx(x, dt):
        lumped_transition(np.ascontiguousarray(x), holder[0], dt, n_sub, model, out)
        return out.copy()

    pts = MerweScaledSigmaPoints(N_STATE, alpha=tuning.sigma_alpha, beta=tuning.sigma_beta, kappa=tuning.sigma_kappa)
    ukf = UnscentedKalmanFilter(dim_x=N_STATE, dim_z=1, dt=dt, fx=fx,
                                hx=lambda x: np.array([x[0] * DEG_PER_RAD]), points=pts)
    fs = initial_filter_state(params.friction, tuning)
    ukf.x, ukf.P = fs.mean.copy(), fs.cov.copy()
    ukf.x[0] = np.radians(tel.position_deg[0])
    ukf.R = np.array([[params.position_noise**2]])
    ukf.Q = np.diag([tuning.process_noise_position * dt, tuning.process_noise_speed * dt, 1e-14, 1e-14])
    best = np.inf
    k = 0
    for _ in range(repeats):  # best of several runs: the figure least disturbed by other load
        started = time.perf_counter()
        for _ in range(steps):
            k += 1
            holder[0] = theta_d[k - 1]
            ukf.predict()
            ukf.update(np.array([tel.position_deg[k]]))
        best = min(best, time.perf_counter() - started)
    return steps / best


def compiled_steps_per_s(tel: Telemetry, params: ValveParams, tuning: FilterTuning, repeats: int = 5) -> float:
    est = initial_estimate(params, tuning)
    ingest(params, tuning, est, tel.t_s[:10], tel.command_ma[:10], tel.position_deg[:10])  # compile/load
    best = np.inf
    for _ in range(repeats):
        started = time.perf_counter()
        ingest(params, tuning, est, tel.t_s, tel.command_ma, tel.position_deg)
        best = min(best, time.perf_counter() - started)
    return tel.t_s.size / best


def run(progress=None) -> dict:
    params = ValveParams()
    out = {}
    tel = telemetry(20_000.0)
    for label, substep in (("one exact piece per sample (default)", 0.1), ("10 substeps per sample", 0.01)):
        tuning = FilterTuning(max_substep_s=substep)
        ref = reference_steps_per_s(tel, params, tuning, steps=1500)
        ours = compiled_steps_per_s(tel, params, tuning)
        out[label] = {"reference_steps_per_s": ref, "steps_per_s": ours, "ratio": ours / ref}
        if progress:
            progress()
    return out
