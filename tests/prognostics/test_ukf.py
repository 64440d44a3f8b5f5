"""The UKF against filterpy 1.4.5 on the valve model and against a linear Kalman filter."""

import math

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from prognostics import FilterTuning, ValveParams, ingest, initial_estimate
from prognostics.simulate import Scenario, simulate
from prognostics.errors import ValveModelError
from prognostics.ukf import (
    cholesky_lower,
    initial_filter_state,
    merwe_weights,
    repair_covariance,
    run_filter,
    sigma_points,
    ukf_step,
    unscented_update,
)
from prognostics.valve import DEG_PER_RAD, command_to_setpoint_rad, lumped_transition

P = ValveParams()
MODEL = P.model_vector()
TUNING = FilterTuning()
DT = 0.1
N_SUB = 10


def telemetry(seconds=60.0, seed=3, fraction=1.0, wear=2e-3):
    sim = simulate(Scenario("t", wear, 0.0, fraction, duration_s=seconds), P, rng=np.random.default_rng(seed))
    return sim


def test_merwe_weights_match_filterpy():
    for alpha, beta, kappa in [(1.0, 2.0, 0.0), (0.5, 2.0, 1.0), (0.1, 2.0, 0.0)]:
        pts = MerweScaledSigmaPoints(4, alpha=alpha, beta=beta, kappa=kappa)
        _, wm, wc = merwe_weights(4, alpha, beta, kappa)
        np.testing.assert_allclose(wm, pts.Wm, rtol=1e-14)
        np.testing.assert_allclose(wc, pts.Wc, rtol=1e-14)


def test_step_by_step_agreement_with_filterpy():
    sim = telemetry(40.0)
    tel = sim.telemetry
    theta_d = command_to_setpoint_rad(tel.command_ma)
    lam, wm, wc = TUNING.weights()
    pts = MerweScaledSigmaPoints(4, alpha=TUNING.sigma_alpha, beta=TUNING.sigma_beta, kappa=TUNING.sigma_kappa)
    holder = {"thd": 0.0}

    def fx(x, dt):
        out = np.empty(4)
        lumped_transition(np.ascontiguousarray(x, dtype=np.float64), holder["thd"], dt, N_SUB, MODEL, out)
        return out

    ref = UnscentedKalmanFilter(dim_x=4, dim_z=1, dt=DT, hx=lambda x: np.array([x[0] * DEG_PER_RAD]), fx=fx,
                                points=pts)
    x = np.array([math.radians(tel.position_deg[0]), 0.0, 1.0, math.log(2e-3)])  # [theta, omega, b, log w_b]
    p = np.diag([1e-5, 2.5e-3, 1e-2, 0.25])
    ref.x, ref.P = x.copy(), p.copy()
    r_var = P.position_noise**2
    ref.R = np.array([[r_var]])
    q = np.diag([1e-8, 1e-4, 1e-12, 1e-12])
    ref.Q = q.copy()
    sig, sig_f, work = np.empty((9, 4)), np.empty((9, 4)), np.empty((4, 4))
    worst_x, worst_p = 0.0, 0.0
    for k in range(1, tel.t_s.size):
        holder["thd"] = theta_d[k - 1]
        ref.predict()
        ref.update(np.array([tel.position_deg[k]]))
        ok, _ = ukf_step(x, p, q, theta_d[k - 1], tel.position_deg[k], r_var, DT, N_SUB, MODEL, lam, wm, wc,
                         sig, sig_f, work, np.empty(4))
        assert ok
        scale_x = np.abs(ref.x) + 1e-12
        worst_x = max(worst_x, float(np.max(np.abs(x - ref.x) / scale_x)))
        worst_p = max(worst_p, float(np.max(np.abs(p - ref.P)) / np.max(np.abs(ref.P))))
    assert worst_x < 1e-9
    assert worst_p < 1e-9


@njit(cache=True)
def _linear_fx(state, dt, out):
    # constant velocity for (theta, omega); (b, w) constant
    out[0] = state[0] + dt * state[1]
    out[1] = state[1]
    out[2] = state[2]
    out[3] = state[3] + 0.1 * dt * state[2]


@pytest.mark.parametrize("with_process_noise", [False, True])
def test_matches_linear_kalman_filter_on_a_linear_model(with_process_noise):
    """With Q = 0 the filter is exactly the Kalman filter. With Q > 0 it is the Kalman filter
    whose innovation and cross covariances come from the propagated points (F P F^T, without
    Q), which is what reusing the propagated sigma points means (filterpy 1.4.5's update)."""
    rng = np.random.default_rng(0)
    dt = 0.1
    f = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0.1 * dt, 1]])
    h = np.array([[DEG_PER_RAD, 0, 0, 0]])
    q = np.diag([1e-6, 1e-4, 1e-6, 1e-8]) if with_process_noise else np.zeros((4, 4))
    r_var = 0.04
    x_kf = np.array([0.0, 0.1, 1.0, 0.0])
    p_kf = np.diag([1e-3, 1e-2, 1e-2, 1e-4])
    x_u, p_u = x_kf.copy(), p_kf.copy()
    lam, wm, wc = merwe_weights(4, 0.5, 2.0, 1.0)
    sig, sig_f, work, out = np.empty((9, 4)), np.empty((9, 4)), np.empty((4, 4)), np.empty(4)
    truth = np.array([0.0, 0.2, 1.0, 0.0])
    for _ in range(200):
        truth = f @ truth
        z = float((h @ truth)[0]) + rng.normal(0, math.sqrt(r_var))
        # linear Kalman filter
        x_kf = f @ x_kf
        p_points = f @ p_kf @ f.T
        p_kf = p_points + q
        s = h @ p_points @ h.T + r_var
        k = p_points @ h.T / s
        x_kf = x_kf + (k * (z - h @ x_kf)).ravel()
        p_kf = p_kf - k @ s @ k.T
        # unscented filter with the same model
        assert sigma_points(x_u, p_u, lam, sig, work)
        for i in range(9):
            _linear_fx(sig[i], dt, out)
            sig_f[i] = out
        unscented_update(x_u, p_u, q, sig_f, z, r_var, wm, wc, np.empty(4))
        np.testing.assert_allclose(x_u, x_kf, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(p_u, p_kf, rtol=1e-9, atol=1e-15)


def test_cholesky_matches_numpy_and_rejects_indefinite():
    a = np.array([[4.0, 1.0, 0.2, 0.0], [1.0, 3.0, 0.1, 0.0], [0.2, 0.1, 2.0, 0.3], [0.0, 0.0, 0.3, 1.0]])
    out = np.empty((4, 4))
    assert cholesky_lower(a, out)
    np.testing.assert_allclose(out, np.linalg.cholesky(a), rtol=1e-14)
    bad = a.copy()
    bad[3, 3] = -1.0
    assert not cholesky_lower(bad, out)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=16, max_size=16), st.lists(st.floats(-6, 0), min_size=4, max_size=4))
def test_repair_makes_any_symmetric_matrix_positive_definite(entries, log_scales):
    a = np.array(entries).reshape(4, 4)
    scales = 10.0 ** np.array(log_scales)
    d = np.diag(scales)
    m = d @ (a + a.T) @ d
    np.fill_diagonal(m, np.abs(np.diag(m)) + 1e-3 * scales**2)
    repair_covariance(m)
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m / np.sqrt(np.outer(np.diag(m), np.diag(m)))) > 0)
    assert cholesky_lower(m, np.empty((4, 4)))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), fraction=st.sampled_from([1.0, 0.6, 0.3]),
       noise=st.floats(0.05, 1.0), wear_rel=st.floats(0.1, 3.0), wear=st.floats(1e-4, 1e-2))
def test_covariance_stays_symmetric_positive_definite(seed, fraction, noise, wear_rel, wear):
    params = ValveParams(position_noise=noise)
    tuning = FilterTuning(initial_wear_rel_std=wear_rel)
    sim = simulate(Scenario("h", wear, 0.0, fraction, duration_s=120.0), params, rng=np.random.default_rng(seed))
    tel = sim.telemetry
    est = initial_estimate(params, tuning)
    for s in range(0, tel.t_s.size, 97):
        est = ingest(params, tuning, est, tel.t_s[s:s + 97], tel.command_ma[s:s + 97],
                     tel.position_deg[s:s + 97]).estimate
        cov = est.filter.cov
        assert np.all(np.isfinite(cov)) and np.all(np.isfinite(est.filter.mean))
        np.testing.assert_array_equal(cov, cov.T)
        assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_variance_control_holds_relative_spread_near_15_percent():
    sim = telemetry(1500.0, seed=5, wear=1e-3)
    tel = sim.telemetry
    res = ingest(P, TUNING, initial_estimate(P, TUNING), tel.t_s, tel.command_ma, tel.position_deg)
    assert res.estimate.filter.converged
    spread = np.sqrt(res.wear_rate_var) / np.abs(res.wear_rate)
    late = spread[res.usage_time_s > 600.0]
    assert 0.10 < np.median(late) < 0.20
    assert abs(np.median(res.wear_rate[res.usage_time_s > 600.0]) / 1e-3 - 1) < 0.25


def test_a_state_saved_with_w_b_itself_loads_with_the_same_rate_and_relative_spread():
    from prognostics.ukf import FilterState
    cov = np.diag([1e-6, 1e-4, 1e-4, (0.3 * 2e-3) ** 2])
    cov[2, 3] = cov[3, 2] = 0.5 * 1e-2 * 0.3 * 2e-3
    old = {"mean": [0.1, 0.0, 1.2, 2e-3], "cov": cov.tolist(), "log_wear_noise": -5.0, "converged": True}
    fs = FilterState.from_dict(old)
    assert fs.wear_rate == pytest.approx(2e-3, rel=1e-12)
    assert fs.wear_rate_std == pytest.approx(0.3 * 2e-3, rel=1e-12)
    assert fs.cov[2, 3] == pytest.approx(0.5 * 1e-2 * 0.3, rel=1e-12)  # correlation kept
    assert FilterState.from_dict(fs.to_dict()).to_dict() == fs.to_dict()


def test_moving_time_per_substep_sees_strokes_a_slow_logger_misses():
    """One motion logged every 0.05 s and, every tenth sample of it, every 0.5 s: f_m from the
    slow log stays near the truth, and its filter stays finite with commands logged late."""
    sim = simulate(Scenario("m", 1e-4, 0.0, 0.6, duration_s=1800.0, sample_period_s=0.05,
                            max_substep_s=0.01), P, rng=np.random.default_rng(4))
    tel = sim.telemetry
    truth = float(np.mean(sim.truth.moving))
    got = {}
    for step in (1, 10):
        t, u, y = tel.t_s[::step], tel.command_ma[::step], tel.position_deg[::step]
        res = ingest(P, TUNING, initial_estimate(P, TUNING), t, u, y)
        got[step] = res.estimate.usage.moving_s / res.estimate.usage.usage_s
    assert got[1] == pytest.approx(truth, abs=0.02)
    # the slow log sees each command up to 0.45 s late, and its filter follows the strokes anyway
    assert got[10] == pytest.approx(truth, abs=0.06)


def test_a_given_starting_friction_and_wear_rate_centre_the_prior_with_the_tunings_spreads():
    params, tuning = ValveParams(), FilterTuning()
    nominal = initial_filter_state(params, tuning)
    started = initial_filter_state(params, tuning, friction=1.7, wear_rate=3e-6)
    assert started.mean[2] == 1.7 and started.mean[3] == math.log(3e-6)
    assert started.cov[2, 2] == pytest.approx((tuning.initial_friction_rel_std * 1.7) ** 2, rel=1e-15)
    assert started.cov[3, 3] == nominal.cov[3, 3] and started.mean[:2].tolist() == nominal.mean[:2].tolist()
    for bad in ({"friction": 0.0}, {"friction": math.nan}, {"wear_rate": -1e-6}, {"wear_rate": math.inf}):
        with pytest.raises(ValveModelError):
            initial_filter_state(params, tuning, **bad)


def _plain_ukf_step(x, p, q, theta_d, z_deg, r_var, dt, n_sub, lam, wm, wc):
    """The filter step as the pieces compose it, one lumped_transition per sigma point (the oracle
    of ukf_step's shared propagation and element-wise copies)."""
    sig, sig_f, work = np.empty((9, 4)), np.empty((9, 4)), np.empty((4, 4))
    ok = sigma_points(x, p, lam, sig, work)
    if not ok:
        repair_covariance(p)
        sigma_points(x, p, lam, sig, work)
    moving = lumped_transition(sig[0], theta_d, dt, n_sub, MODEL, sig_f[0])
    for i in range(1, 9):
        lumped_transition(sig[i], theta_d, dt, n_sub, MODEL, sig_f[i])
    unscented_update(x, p, q, sig_f, z_deg, r_var, wm, wc, np.empty(4))
    return ok, moving


@pytest.mark.parametrize("n_sub", [1, 10])
def test_step_equals_the_plain_composition_of_its_pieces(n_sub):
    """From a new valve's prior (log w_b spread 2: sigma points decades apart, crossing the
    deadband at different instants) to a settled filter."""
    tel = telemetry(300.0, seed=11, fraction=0.7).telemetry
    theta_d = command_to_setpoint_rad(tel.command_ma)
    tuning = TUNING.resolve(P)
    lam, wm, wc = tuning.weights()
    fs = initial_filter_state(P, tuning)
    x, p = fs.mean.copy(), fs.cov.copy()
    x[0] = math.radians(tel.position_deg[0])
    q = np.diag([tuning.process_noise_position * DT, tuning.process_noise_speed * DT, 1e-14, 1e-8])
    r_var = P.position_noise**2
    sig, sig_f, work = np.empty((9, 4)), np.empty((9, 4)), np.empty((4, 4))
    worst = 0.0
    for k in range(1, tel.t_s.size):
        x_ref, p_ref = x.copy(), p.copy()
        ref = _plain_ukf_step(x_ref, p_ref, q, theta_d[k - 1], tel.position_deg[k], r_var, DT, n_sub, lam, wm, wc)
        got = ukf_step(x, p, q, theta_d[k - 1], tel.position_deg[k], r_var, DT, n_sub, MODEL, lam, wm, wc,
                       sig, sig_f, work, np.empty(4))
        assert got == ref
        worst = max(worst, float(np.max(np.abs(x - x_ref) / (np.abs(x_ref) + 1e-300))),
                    float(np.max(np.abs(p - p_ref)) / np.max(np.abs(p_ref))))
        x, p = x_ref, p_ref  # both go on from the oracle's state
    assert worst < 1e-13


@pytest.mark.parametrize("bad", [math.inf, math.nan])
def test_a_step_that_is_not_finite_keeps_the_damage_estimate_and_reacquires(bad):
    tuning = TUNING.resolve(P)
    lam, wm, wc = tuning.weights()
    fs = initial_filter_state(P, tuning)
    x, p = fs.mean.copy(), fs.cov.copy()
    t = np.arange(4) * DT
    z = np.array([10.0, 10.0, 10.0, bad])
    outs = [np.empty(4) for _ in range(7)]
    _, _, repairs, reacq = run_filter(x, p, fs.log_wear_noise, False, math.nan, 0.5, t, np.full(4, 0.2), z, MODEL,
                                      tuning.tuning_vector(P.position_noise**2), lam, wm, wc, *outs)
    _, b_out, w_out, pbb_out, pww_out, dt_out, _ = outs
    assert (repairs, reacq) == (1, 2)  # the first sample, then the step that went non-finite
    assert b_out[3] == b_out[2] and w_out[3] == w_out[2] and pbb_out[3] == pbb_out[2] and pww_out[3] == pww_out[2]
    assert np.all(np.isfinite(b_out)) and np.all(np.isfinite(pww_out)) and dt_out[3] == pytest.approx(DT)
    assert p[0, 2] == 0.0 and p[1, 3] == 0.0  # position and speed re-acquired, uncorrelated with the damage
