"""Unscented Kalman filter for joint estimation of [theta, omega, b, w_b] on the lumped model,
with variance control of the wear parameter (Daigle & Goebel 2013).

The per-sample work (sigma points, propagation with substeps, update, variance control) is
one compiled loop over a batch; the Python side only packs and unpacks values.

Sigma points are van der Merwe's scaled set. The update reuses the propagated sigma points,
as filterpy 1.4.5 and NASA's MATLAB UKF do (filterpy 2.x re-draws them from the prior).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from functools import lru_cache

import numpy as np
from numba import njit

from prognostics.errors import ValveModelError
from prognostics.rul import wear_rate_for_life
from prognostics.valve import DEG_PER_RAD, FASTMATH, ValveParams, lumped_step, lumped_step_shared

N_STATE = 4
I_THETA, I_OMEGA, I_FRICTION, I_WEAR = range(N_STATE)

# Innovations beyond this many standard deviations do not update the damage states.
GATE_SIGMA = 5.0

# Layout of the packed tuning vector handed to the compiled loop.
(T_Q_THETA, T_Q_OMEGA, T_Q_FRICTION, T_MEAS_VAR, T_GAP, T_MAX_SUBSTEP, T_OMEGA0_VAR,
 T_TARGET_INITIAL, T_TARGET_FINAL, T_VC_GAIN, T_LOG_RHO_MIN, T_LOG_RHO_MAX) = range(12)
TUNING_VECTOR_SIZE = 12


# Defaults that derive from the valve model (see FilterTuning.resolve):
# the prior wear rate is the one that would end the valve's life after this much full-speed motion
PRIOR_LIFE_MOTION_S = 10_000.0
# speed process noise per second, relative to the nominal steady speed squared
SPEED_NOISE_REL = 7.7e-3


@dataclass(frozen=True, slots=True)
class FilterTuning:
    """Filter settings of a valve model. Rates are per second of usage time.

    The filter estimates log w_b (the wear rate's logarithm): the rate stays positive, its
    relative spread is the standard deviation of its logarithm, and a prior spanning decades
    of wear rates is a Gaussian. Settings left ``None`` derive from the valve model
    (``resolve``): the prior wear rate from ``PRIOR_LIFE_MOTION_S`` of full-speed motion to
    end of life, the speed process noise from the nominal steady speed.
    """

    initial_wear_rate: float | None = None  # prior median of w_b, s/rad^2 (None: from the model)
    initial_wear_rel_std: float = 2.0  # prior std of log w_b (relative spread of w_b)
    initial_friction_rel_std: float = 0.1  # prior std of b over the nominal friction
    initial_speed_std: float = 0.05  # prior std of omega, rad/s
    process_noise_position: float = 1e-7  # rad^2/s
    process_noise_speed: float | None = None  # (rad/s)^2/s (None: SPEED_NOISE_REL omega_ss^2)
    process_noise_friction: float = 1e-10  # (N m s/rad)^2/s, relative to b^2 (see below)
    target_spread_initial: float = 0.5  # relative std of w_b controlled to until reached
    target_spread_final: float = 0.15  # ... and afterwards
    spread_gain: float = 0.05  # variance-control gain, 1/s
    initial_wear_noise: float = 1e-3  # initial std rate of log w_b's random walk, 1/sqrt(s)
    gap_s: float = 2.0  # a longer gap between samples is not usage time (4x the slowest logger period)
    max_substep_s: float = 0.1  # longest piece b is held constant over; the motor itself is solved exactly
    sigma_alpha: float = 1.0
    sigma_beta: float = 2.0
    sigma_kappa: float = 0.0
    moving_block_s: float = 120.0  # block length for the moving-fraction spread, s
    trend_interval_s: float = 10.0  # usage time between wear-trend samples, s
    trend_warmup_s: float = 600.0  # usage time after convergence before the trend records, s
    trend_min_span: float = 0.1  # friction span (share of new-to-EOL) before the trend is used
    min_wear_rel_std: float = 0.005  # floor of w_b's relative std used for prediction
    min_friction_rel_std: float = 0.001  # floor of b's relative std used for prediction
    interval_scale: float = 0.7  # realized over modelled spread of a tracking prognosis (see predict)
    # a factor on tracking prognoses' intervals set from the model's ended lives (the
    # scorecard's lives_interval_scale_suggested); divided back out of the forecast record, so the
    # valves' own calibration does not see it (see predict, record_forecast)
    lives_interval_scale: float = 1.0
    rul_cap_s: float = 1.0e9  # RUL reported for draws that never reach EOL, s

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None and f.name in _DERIVED:
                continue
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValveModelError(f"tuning {f.name} must be a finite number, was {value!r}",
                                      field=f.name, value=value)
        positive = ("initial_wear_rate", "initial_wear_rel_std", "initial_friction_rel_std",
                    "initial_speed_std", "process_noise_position", "process_noise_speed",
                    "target_spread_initial", "target_spread_final", "spread_gain",
                    "initial_wear_noise", "gap_s", "max_substep_s", "sigma_alpha",
                    "moving_block_s", "trend_interval_s", "trend_warmup_s", "min_wear_rel_std", "min_friction_rel_std",
                    "interval_scale", "lives_interval_scale", "rul_cap_s")
        for name in positive:
            if getattr(self, name) is not None and getattr(self, name) <= 0:
                raise ValveModelError(f"tuning {name} must be positive, was {getattr(self, name)!r}",
                                      field=name, value=getattr(self, name))
        if self.process_noise_friction < 0:
            raise ValveModelError(
                f"tuning process_noise_friction must be non-negative, was {self.process_noise_friction!r}",
                field="process_noise_friction", value=self.process_noise_friction)
        if self.target_spread_final > self.target_spread_initial:
            raise ValveModelError(
                f"tuning target_spread_final must not exceed target_spread_initial "
                f"({self.target_spread_initial!r}), was {self.target_spread_final!r}",
                field="target_spread_final", value=self.target_spread_final)
        if N_STATE + self.sigma_lambda <= 0:
            raise ValveModelError(
                f"tuning sigma points need alpha^2 (n + kappa) > 0, were alpha={self.sigma_alpha!r}, "
                f"kappa={self.sigma_kappa!r}", field="sigma_alpha", value=self.sigma_alpha)

    def resolve(self, params: "ValveParams") -> "FilterTuning":
        """This tuning with every ``None`` replaced by its value derived from ``params`` (cached)."""
        if self.initial_wear_rate is not None and self.process_noise_speed is not None:
            return self
        return _resolved(self, params)

    @property
    def sigma_lambda(self) -> float:
        return self.sigma_alpha**2 * (N_STATE + self.sigma_kappa) - N_STATE

    def weights(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(lambda, Wm, Wc) of the scaled sigma points, shapes (), (2n+1,), (2n+1,)."""
        return _cached_weights(self.sigma_alpha, self.sigma_beta, self.sigma_kappa)

    def tuning_vector(self, measurement_var_deg2: float) -> np.ndarray:
        """Packed float64 vector for the compiled loop (read-only, cached per tuning)."""
        return _cached_tuning_vector(self, measurement_var_deg2)

    def _build_tuning_vector(self, measurement_var_deg2: float) -> np.ndarray:
        v = np.empty(TUNING_VECTOR_SIZE)
        v[T_Q_THETA] = self.process_noise_position
        v[T_Q_OMEGA] = self.process_noise_speed
        v[T_Q_FRICTION] = self.process_noise_friction
        v[T_MEAS_VAR] = measurement_var_deg2
        v[T_GAP] = self.gap_s
        v[T_MAX_SUBSTEP] = self.max_substep_s
        v[T_OMEGA0_VAR] = self.initial_speed_std**2
        v[T_TARGET_INITIAL] = self.target_spread_initial
        v[T_TARGET_FINAL] = self.target_spread_final
        v[T_VC_GAIN] = self.spread_gain
        v[T_LOG_RHO_MIN] = math.log(1e-7)
        v[T_LOG_RHO_MAX] = math.log(1.0)
        return v

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


_DERIVED = ("initial_wear_rate", "process_noise_speed")


@lru_cache(maxsize=1024)
def _resolved(tuning: FilterTuning, params: ValveParams) -> FilterTuning:
    values = {}
    if tuning.initial_wear_rate is None:
        values["initial_wear_rate"] = wear_rate_for_life(params, PRIOR_LIFE_MOTION_S)
    if tuning.process_noise_speed is None:
        values["process_noise_speed"] = SPEED_NOISE_REL * params.nominal_steady_speed**2
    return replace(tuning, **values) if values else tuning


@lru_cache(maxsize=256)
def _cached_weights(alpha: float, beta: float, kappa: float) -> tuple[float, np.ndarray, np.ndarray]:
    lam, wm, wc = merwe_weights(N_STATE, alpha, beta, kappa)
    wm.setflags(write=False)
    wc.setflags(write=False)
    return lam, wm, wc


@lru_cache(maxsize=256)
def _cached_tuning_vector(tuning: "FilterTuning", measurement_var_deg2: float) -> np.ndarray:
    v = tuning._build_tuning_vector(measurement_var_deg2)
    v.setflags(write=False)
    return v


def merwe_weights(n: int, alpha: float, beta: float, kappa: float) -> tuple[float, np.ndarray, np.ndarray]:
    """Weights of van der Merwe's scaled sigma points (as filterpy's MerweScaledSigmaPoints)."""
    lam = alpha**2 * (n + kappa) - n
    c = 0.5 / (n + lam)
    wm = np.full(2 * n + 1, c)
    wc = np.full(2 * n + 1, c)
    wm[0] = lam / (n + lam)
    wc[0] = lam / (n + lam) + (1.0 - alpha**2 + beta)
    return lam, wm, wc


@dataclass(frozen=True, slots=True)
class FilterState:
    """The filter as a value: mean (4,) of [theta, omega, b, log w_b], covariance (4, 4) and
    variance-control state."""

    mean: np.ndarray
    cov: np.ndarray
    log_wear_noise: float  # log of the relative std rate of w_b's random walk, log(1/sqrt(s))
    converged: bool  # the initial relative spread has been reached
    repairs: int = 0  # times the covariance had to be repaired

    @property
    def wear_rate(self) -> float:
        """Median of w_b, s/rad^2."""
        return math.exp(self.mean[I_WEAR])

    @property
    def wear_rate_std(self) -> float:
        """Standard deviation of w_b (first order in the spread of log w_b), s/rad^2."""
        return self.wear_rate * math.sqrt(max(self.cov[I_WEAR, I_WEAR], 0.0))

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "cov": self.cov.tolist(),
                "log_wear_noise": self.log_wear_noise, "converged": self.converged,
                "repairs": self.repairs, "wear_state": "log"}

    @classmethod
    def from_dict(cls, d: dict) -> "FilterState":
        mean = _owned(np.array(d["mean"], dtype=np.float64), (N_STATE,))
        cov = _owned(np.array(d["cov"], dtype=np.float64), (N_STATE, N_STATE))
        log_rho = float(d["log_wear_noise"])
        if d.get("wear_state") != "log":
            # a state saved when the filter estimated w_b itself: same rate and relative spread
            w = max(mean[I_WEAR], 1e-12)
            mean[I_WEAR] = math.log(w)
            cov[I_WEAR, :] /= w
            cov[:, I_WEAR] /= w
        return cls(mean=mean, cov=cov, log_wear_noise=log_rho, converged=bool(d["converged"]),
                   repairs=int(d.get("repairs", 0)))


def _owned(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` (a new array) in ``shape``: itself when it has it, else a reshaped copy."""
    return a if a.shape == shape else a.reshape(shape).copy()


# -- compiled kernels ----------------------------------------------------------------------------
# The per-sample kernels are inlined into run_filter's loop (inline="always"): a call that passes
# arrays costs atomic reference-count updates per array, and inlined, the small loops unroll with
# the state in registers (a third of the core figure's time went to the calls).


@njit(cache=True, fastmath=FASTMATH, inline="always")
def cholesky_lower(a, out):
    """Lower Cholesky factor of an (N_STATE, N_STATE) SPD matrix into ``out``; False if not
    positive definite. (The compiled kernels take their sizes from N_STATE, a compile-time
    constant, so that the small loops are unrolled.)"""
    n = N_STATE
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
    for j in range(n):
        s = a[j, j]
        for k in range(j):
            s -= out[j, k] * out[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        out[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= out[i, k] * out[j, k]
            out[i, j] = s / d
    return True


@njit(cache=True, fastmath=FASTMATH)
def repair_covariance(p):
    """Make ``p`` symmetric positive definite in place, keeping its variances' scales.

    Works on the correlation matrix so that states of very different magnitude (theta in rad,
    w_b ~ 1e-3) are treated alike: eigenvalues are floored at 1e-9.
    """
    n = p.shape[0]
    d = np.empty(n)
    for i in range(n):
        d[i] = math.sqrt(max(p[i, i], 1e-300))
    c = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            c[i, j] = 0.5 * (p[i, j] + p[j, i]) / (d[i] * d[j])
    vals, vecs = np.linalg.eigh(c)
    for i in range(n):
        vals[i] = max(vals[i], 1e-9)
    c2 = (vecs * vals) @ vecs.T
    for i in range(n):
        for j in range(i, n):
            v = 0.5 * (c2[i, j] + c2[j, i]) * d[i] * d[j]
            p[i, j] = v
            p[j, i] = v


@njit(cache=True, fastmath=FASTMATH, inline="always")
def sigma_points(x, p, lam, out, work):
    """Scaled sigma points of N(x, p) into ``out`` (2n+1, n); False if p is not PD.

    The columns of sqrt(n + lambda) * chol(p) are the offsets (work (n, n) holds chol(p)).
    """
    n = N_STATE
    if not cholesky_lower(p, work):
        return False
    scale = math.sqrt(n + lam)
    for j in range(n):
        out[0, j] = x[j]
    for k in range(n):
        for j in range(n):
            d = scale * work[j, k]
            out[k + 1, j] = x[j] + d
            out[n + k + 1, j] = x[j] - d
    return True


@njit(cache=True, fastmath=FASTMATH, inline="always")
def unscented_update(x, p, q, sig_f, z_deg, r_var, wm, wc, pxz):
    """Prior from propagated sigma points ``sig_f`` (2n+1, n), then the update with the
    position measurement z_deg (eq. 15: y = theta in degrees), in place on x (n,), p (n, n).

    The update reuses the propagated points (filterpy 1.4.5's behaviour): the innovation
    variance and cross covariance come from the points' spread, without Q. The measurement is
    linear in theta, so both are read off the first row of the points' covariance. ``sig_f``
    is overwritten with the deviations from the mean; pxz (n,) is scratch. An innovation beyond
    GATE_SIGMA standard deviations updates theta and omega only.
    """
    n = N_STATE
    m = 2 * N_STATE + 1
    for j in range(n):
        s = 0.0
        for i in range(m):
            s += wm[i] * sig_f[i, j]
        x[j] = s
    for i in range(m):
        for j in range(n):
            sig_f[i, j] -= x[j]
    for a in range(n):  # the points' covariance, upper triangle, into p
        for b in range(a, n):
            s = 0.0
            for i in range(m):
                s += wc[i] * sig_f[i, a] * sig_f[i, b]
            p[a, b] = s
    c = DEG_PER_RAD
    s_zz = c * c * p[0, 0] + r_var
    for a in range(n):
        pxz[a] = c * p[0, a]
    innovation = z_deg - c * x[0]
    if innovation * innovation > GATE_SIGMA * GATE_SIGMA * s_zz:
        # an innovation the model cannot explain (a command logged after the valve had
        # started, a knock on the sensor) corrects position and speed but not the damage
        for a in range(2, n):
            pxz[a] = 0.0
    for a in range(n):
        x[a] += pxz[a] / s_zz * innovation
    for a in range(n):
        for b in range(a, n):
            v = p[a, b] + q[a, b] - pxz[a] * pxz[b] / s_zz
            p[a, b] = v
            p[b, a] = v


@njit(cache=True, fastmath=FASTMATH, inline="always")
def ukf_step(x, p, q, theta_d, z_deg, r_var, dt, n_sub, model, lam, wm, wc, sig, sig_f, work, vec):
    """One step of the lumped-model filter in place: sigma points of (x, p), propagation over
    dt with ``n_sub`` substeps at set-point theta_d, then the update with z_deg.

    x (4,), p (4, 4), q (4, 4) process noise of this step; sig, sig_f (9, 4), work (4, 4) and
    vec (4,) are scratch. Returns (False when p had to be repaired before drawing sigma points,
    the moving time of the prior mean's trajectory over dt, s).
    """
    ok = sigma_points(x, p, lam, sig, work)
    if not ok:
        repair_covariance(p)
        sigma_points(x, p, lam, sig, work)
    n = N_STATE
    # the points along the last Cholesky column (n and 2n) differ from the centre only in
    # log w_b, which does not act on the motion: one trajectory serves the three
    theta, omega, b, b_lo, b_hi, moving_s = lumped_step_shared(
        sig[0, 0], sig[0, 1], sig[0, 2], sig[0, 3], sig[n, 3], sig[2 * n, 3], theta_d, dt, n_sub, model)
    for i in (0, n, 2 * n):
        sig_f[i, 0] = theta
        sig_f[i, 1] = omega
        sig_f[i, 3] = sig[i, 3]
    sig_f[0, 2] = b
    sig_f[n, 2] = b_lo
    sig_f[2 * n, 2] = b_hi
    for i in range(1, 2 * n):
        if i != n:  # element-wise: a row view would cost two atomic reference-count updates
            theta, omega, b, _ = lumped_step(sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3], theta_d, dt, n_sub, model)
            sig_f[i, 0] = theta
            sig_f[i, 1] = omega
            sig_f[i, 2] = b
            sig_f[i, 3] = sig[i, 3]
    unscented_update(x, p, q, sig_f, z_deg, r_var, wm, wc, vec)
    return ok, moving_s


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _reacquire(x, p, z_deg, r_var, omega0_var):
    """Position from the measurement, speed at rest, both uncorrelated with the damage."""
    x[0] = z_deg / DEG_PER_RAD
    x[1] = 0.0
    for j in range(2, N_STATE):
        p[0, j] = 0.0
        p[j, 0] = 0.0
        p[1, j] = 0.0
        p[j, 1] = 0.0
    p[0, 1] = 0.0
    p[1, 0] = 0.0
    p[0, 0] = r_var / (DEG_PER_RAD * DEG_PER_RAD)
    p[1, 1] = omega0_var


@njit(cache=True, nogil=True, fastmath=FASTMATH)
def run_filter(x, p, log_rho, converged, t_prev, u_prev, t, theta_d, z_deg, model, tun, lam, wm, wc,
               omega_out, b_out, w_out, pbb_out, pww_out, dt_out, moving_out):
    """Filter a batch in place; returns (log_rho, converged, repairs, reacquisitions).

    Per sample k: speed, b, log w_b and their variances, the usage time ending at k
    (``dt_out``, 0 after a gap or at the start) and the moving time of the model's mean
    trajectory over it (``moving_out``, counted per substep, so sample periods longer than a
    stroke do not hide motion).

    ``t_prev`` is NaN before the first sample ever. The command in effect over
    (t[k-1], t[k]] is the one logged at t[k-1] (``u_prev`` carries it across batches).
    """
    n_state = N_STATE
    if x.shape[0] != N_STATE or p.shape[0] != N_STATE or p.shape[1] != N_STATE:
        raise ValueError("run_filter: the lumped model has 4 states")
    m = 2 * n_state + 1
    sig = np.empty((m, n_state))
    sig_f = np.empty((m, n_state))
    work = np.empty((n_state, n_state))
    vec = np.empty(n_state)
    q = np.zeros((n_state, n_state))
    x_keep = np.empty(n_state)
    p_keep = np.empty((n_state, n_state))
    gap = tun[T_GAP]
    max_sub = tun[T_MAX_SUBSTEP]
    r_var = tun[T_MEAS_VAR]
    gain = tun[T_VC_GAIN]
    repairs = 0
    reacq = 0
    prev_t = t_prev
    prev_u = u_prev
    for k in range(t.shape[0]):
        dt = t[k] - prev_t
        if not (dt <= gap):  # first sample ever, or a gap: re-acquire position and speed
            _reacquire(x, p, z_deg[k], r_var, tun[T_OMEGA0_VAR])
            dt_out[k] = 0.0
            moving_out[k] = 0.0
            reacq += 1
        else:
            n_sub = max(1, int(math.ceil(dt / max_sub - 1e-9)))
            rho = math.exp(log_rho)
            q[0, 0] = tun[T_Q_THETA] * dt
            q[1, 1] = tun[T_Q_OMEGA] * dt
            q[2, 2] = tun[T_Q_FRICTION] * x[2] * x[2] * dt
            q[3, 3] = rho * rho * dt  # random walk of log w_b
            for i in range(n_state):
                x_keep[i] = x[i]
                for j in range(n_state):
                    p_keep[i, j] = p[i, j]
            ok, moving_s = ukf_step(x, p, q, prev_u, z_deg[k], r_var, dt, n_sub, model, lam, wm, wc,
                                    sig, sig_f, work, vec)
            if not ok:
                repairs += 1
            # v * 0 is 0 for a finite v and NaN otherwise: one comparison for all 20 values
            # (a branch per value costs a fifth of the step)
            nonfinite = 0.0
            for i in range(n_state):
                nonfinite += x[i] * 0.0
                for j in range(n_state):
                    nonfinite += p[i, j] * 0.0
            if not nonfinite == 0.0:
                # a measurement the model cannot follow (e.g. a command logged late): keep the
                # damage estimate from before the step and re-acquire position and speed
                for i in range(n_state):
                    x[i] = x_keep[i]
                    for j in range(n_state):
                        p[i, j] = p_keep[i, j]
                _reacquire(x, p, z_deg[k], r_var, tun[T_OMEGA0_VAR])
                repairs += 1
                reacq += 1
            moving_out[k] = moving_s
            # variance control of w_b's relative spread (Daigle & Goebel 2013): the std of log w_b
            spread = math.sqrt(max(p[3, 3], 0.0))
            if not converged and spread <= tun[T_TARGET_INITIAL]:
                converged = True
            target = tun[T_TARGET_FINAL] if converged else tun[T_TARGET_INITIAL]
            log_rho += gain * dt * (target - spread) / target
            log_rho = min(max(log_rho, tun[T_LOG_RHO_MIN]), tun[T_LOG_RHO_MAX])
            dt_out[k] = dt
        omega_out[k] = x[1]
        b_out[k] = x[2]
        w_out[k] = x[3]
        pbb_out[k] = p[2, 2]
        pww_out[k] = p[3, 3]
        prev_t = t[k]
        prev_u = theta_d[k]
    return log_rho, converged, repairs, reacq


def initial_filter_state(params: ValveParams, tuning: FilterTuning, *, friction: float | None = None,
                         wear_rate: float | None = None) -> FilterState:
    """Prior before the first sample; position and speed are set from the first measurement.

    ``friction`` (N m s/rad) and ``wear_rate`` (w_b, s/rad^2) centre the prior elsewhere than the
    model's nominal friction and the tuning's prior wear rate (a repaired valve that is not as
    good as new); their spreads stay the tuning's."""
    tuning = tuning.resolve(params)
    start_friction = params.friction if friction is None else friction
    start_wear_rate = tuning.initial_wear_rate if wear_rate is None else wear_rate
    if not (math.isfinite(start_friction) and start_friction > 0):
        raise ValveModelError(f"initial friction must be a positive finite number, was {friction!r}",
                              field="friction", value=friction)
    if not (math.isfinite(start_wear_rate) and start_wear_rate > 0):
        raise ValveModelError(f"initial wear rate must be a positive finite number, was {wear_rate!r}",
                              field="wear_rate", value=wear_rate)
    mean = np.array([0.0, 0.0, start_friction, math.log(start_wear_rate)])
    cov = np.diag([1e-4, tuning.initial_speed_std**2,
                   (tuning.initial_friction_rel_std * start_friction) ** 2,
                   tuning.initial_wear_rel_std**2])
    return FilterState(mean=mean, cov=cov, log_wear_noise=math.log(tuning.initial_wear_noise),
                       converged=False)


__all__ = [
    "DEG_PER_RAD", "FilterState", "FilterTuning", "N_STATE", "cholesky_lower", "initial_filter_state",
    "merwe_weights", "repair_covariance", "run_filter", "sigma_points", "ukf_step", "unscented_update",
]
