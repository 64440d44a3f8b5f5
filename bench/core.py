"""Core filter throughput: the compiled batch filter against filterpy's UnscentedKalmanFilter
on the same lumped model, sigma points, substeps and telemetry."""

from __future__ import annotations

import time
from collections.abc import Callable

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


class _Reference:
    """filterpy 1.4.5's UKF loop: one Python call of the compiled transition per sigma point."""

    def __init__(self, tel: Telemetry, params: ValveParams, tuning: FilterTuning):
        self.args = (tel, params, tuning)
        tuning = tuning.resolve(params)  # the defaults derived from the valve model
        model = params.model_vector()
        dt = float(tel.t_s[1] - tel.t_s[0])
        n_sub = substeps_for(dt, tuning.max_substep_s)
        self.theta_d = command_to_setpoint_rad(tel.command_ma)
        self.z = tel.position_deg
        holder = self.holder = [0.0]
        out = np.empty(N_STATE)

        def fx(x, dt):
            lumped_transition(np.ascontiguousarray(x), holder[0], dt, n_sub, model, out)
            return out.copy()

        pts = MerweScaledSigmaPoints(N_STATE, alpha=tuning.sigma_alpha, beta=tuning.sigma_beta,
                                     kappa=tuning.sigma_kappa)
        ukf = self.ukf = UnscentedKalmanFilter(dim_x=N_STATE, dim_z=1, dt=dt, fx=fx,
                                               hx=lambda x: np.array([x[0] * DEG_PER_RAD]), points=pts)
        fs = initial_filter_state(params, tuning)
        ukf.x, ukf.P = fs.mean.copy(), fs.cov.copy()
        ukf.x[0] = np.radians(tel.position_deg[0])
        ukf.R = np.array([[params.position_noise**2]])
        ukf.Q = np.diag([tuning.process_noise_position * dt, tuning.process_noise_speed * dt, 1e-14, 1e-14])
        self.k = 0

    def steps_per_s(self, steps: int) -> float:
        if self.k + steps >= self.z.size:  # out of telemetry: start over from the first sample
            self.__init__(*self.args)
        started = time.perf_counter()
        for _ in range(steps):
            self.k += 1
            self.holder[0] = self.theta_d[self.k - 1]
            self.ukf.predict()
            self.ukf.update(np.array([self.z[self.k]]))
        return steps / (time.perf_counter() - started)


def reference_steps_per_s(tel: Telemetry, params: ValveParams, tuning: FilterTuning, steps: int,
                          repeats: int = 7) -> float:
    """Median of ``repeats`` runs of ``steps`` reference steps."""
    ref = _Reference(tel, params, tuning)
    return float(np.median([ref.steps_per_s(steps) for _ in range(repeats)]))


def _compiled_once(tel: Telemetry, params: ValveParams, tuning: FilterTuning, n: int) -> float:
    est = initial_estimate(params, tuning)
    started = time.perf_counter()
    ingest(params, tuning, est, tel.t_s[:n], tel.command_ma[:n], tel.position_deg[:n])
    return n / (time.perf_counter() - started)


def reference_meter() -> Callable[[], float]:
    """The default configuration's reference: each call measures 2000 more steps (steps/s)."""
    ref = _Reference(telemetry(1500.0), ValveParams(), FilterTuning())
    ref.steps_per_s(200)  # warm
    return lambda: ref.steps_per_s(2000)


def run(progress=None, rounds: int = 9) -> dict:
    """Reference and compiled filter measured in alternation, ``rounds`` times each, so that
    both see the same machine speed (it drifts on shared hosts); ratios are per-round medians."""
    params = ValveParams()
    out = {}
    tel = telemetry(3_000.0)
    for label, substep in (("one exact piece per sample (default)", 0.1), ("10 substeps per sample", 0.01)):
        tuning = FilterTuning(max_substep_s=substep)
        ref = _Reference(tel, params, tuning)
        _compiled_once(tel, params, tuning, 100)  # load the compiled kernels
        refs, ours = [], []
        for _ in range(rounds):
            refs.append(ref.steps_per_s(1000))
            ours.append(_compiled_once(tel, params, tuning, 30_000))
        ratios = [o / r for o, r in zip(ours, refs)]
        out[label] = {"reference_steps_per_s": float(np.median(refs)), "steps_per_s": float(np.median(ours)),
                      "ratio": float(np.median(ratios)), "ratio_min": float(min(ratios)),
                      "ratio_max": float(max(ratios))}
        if progress:
            progress()
    return out
