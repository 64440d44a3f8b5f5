"""The rotary valve actuator: parameters with units, positioner/motor dynamics (eqs. 5-15),
damage (eqs. 16-17) and the end-of-life threshold (eqs. 18-19).

The compiled kernels here are shared by the simulator (full model), the filter (lumped model)
and the offline surrogate (always-moving submodel).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from functools import lru_cache

import numpy as np
from numba import njit

from prognostics.errors import ValveModelError

DEG_PER_RAD = 180.0 / math.pi
FULL_STROKE_RAD = math.pi / 2.0  # quarter-turn valve
COMMAND_MIN_MA = 4.0
COMMAND_SPAN_MA = 16.0

# Kernels are compiled once and cached on disk (numba cache=True). numba's cache does not
# follow calls across modules: after editing a kernel here, delete prognostics/__pycache__/*.nb*
# or the filter (ukf.py) keeps the old code inlined.
#
# Floating-point relaxations for the compiled kernels: contraction and reassociation only.
# NaN/inf semantics are kept ("nnan"/"ninf" would break the first-sample and gap checks).
FASTMATH = {"contract", "reassoc", "arcp", "nsz"}

# Layout of the packed model vector handed to compiled kernels.
M_INERTIA, M_MOTOR_CONSTANT, M_RESISTANCE, M_FRICTION, M_SUPPLY_VOLTAGE, M_DEADBAND, M_MOVING_THRESHOLD = range(7)
MODEL_VECTOR_SIZE = 7


@dataclass(frozen=True, slots=True)
class ValveParams:
    """Physical parameters of one valve model (SI units; position noise in degrees).

    The defaults describe a small quarter-turn actuator: a 90-degree stroke at full voltage in
    about 4.4 s (nominal steady speed 0.36 rad/s), a mechanical time constant of about 0.02 s,
    a 1.1-degree positioner deadband, and end of life when the 90-degree stroke takes longer
    than 7.9 s (steady speed below 0.2 rad/s), i.e. when the lumped friction has grown by ~80%.
    """

    inertia: float = 0.02  # J, kg m^2
    motor_constant: float = 0.15  # K, N m/A (= V s/rad)
    resistance: float = 10.0  # R, nominal motor resistance, ohm
    friction: float = 1.0  # b, nominal friction coefficient, N m s/rad
    supply_voltage: float = 24.0  # Vu, V
    deadband: float = 0.02  # db, rad
    min_steady_speed: float = 0.2  # omega_ss^-, rad/s (eq. 19)
    position_noise: float = 0.2  # standard deviation of the position sensor, deg
    moving_threshold: float = 0.01  # |omega| above which the valve counts as moving, rad/s

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ValveModelError(f"{f.name} must be a number, was {value!r}", field=f.name, value=value)
            if not math.isfinite(value):
                raise ValveModelError(f"{f.name} must be finite, was {value!r}", field=f.name, value=value)
        for name in ("inertia", "motor_constant", "resistance", "friction", "supply_voltage",
                     "min_steady_speed", "position_noise", "moving_threshold"):
            if getattr(self, name) <= 0:
                raise ValveModelError(f"{name} must be positive, was {getattr(self, name)!r}", field=name,
                                      value=getattr(self, name))
        if not 0 <= self.deadband < FULL_STROKE_RAD / 2:
            raise ValveModelError(f"deadband must be in [0, pi/4) rad, was {self.deadband!r}", field="deadband",
                                  value=self.deadband)
        nominal = self.nominal_steady_speed
        if self.min_steady_speed >= nominal:
            raise ValveModelError(
                f"min_steady_speed must be below the nominal steady speed {nominal:.6g} rad/s, "
                f"was {self.min_steady_speed!r}", field="min_steady_speed", value=self.min_steady_speed
            )
        if self.moving_threshold >= nominal:
            raise ValveModelError(
                f"moving_threshold must be below the nominal steady speed {nominal:.6g} rad/s, "
                f"was {self.moving_threshold!r}", field="moving_threshold", value=self.moving_threshold
            )

    # -- derived quantities ------------------------------------------------------------------

    def steady_speed(self, friction: float | np.ndarray, resistance: float | np.ndarray | None = None):
        """Steady-state speed at full voltage, rad/s (eq. 18)."""
        r = self.resistance if resistance is None else resistance
        k = self.motor_constant
        return self.supply_voltage * k / (k * k + np.asarray(friction) * r)

    def steady_speed_one(self, friction: float) -> float:
        """``steady_speed`` of one friction at the nominal resistance as a Python float, rad/s:
        the same operations in the same order, without a 0-d array and numpy scalars."""
        k = self.motor_constant
        return self.supply_voltage * k / (k * k + float(friction) * self.resistance)

    @property
    def nominal_steady_speed(self) -> float:
        return steady_speed_at(self.friction, self.motor_constant, self.resistance, self.supply_voltage)

    @property
    def eol_friction(self) -> float:
        """Lumped friction (at nominal resistance) at which eq. 19 trips, N m s/rad."""
        return eol_friction_at(self.motor_constant, self.resistance, self.supply_voltage, self.min_steady_speed)

    @property
    def max_stroke_time_s(self) -> float:
        """Longest acceptable 90-degree stroke, s (the EOL threshold in stroke-time form)."""
        return FULL_STROKE_RAD / self.min_steady_speed

    @property
    def time_constant_s(self) -> float:
        """Mechanical time constant J / (b + K^2/R) at nominal friction, s."""
        return self.inertia / (self.friction + self.motor_constant**2 / self.resistance)

    def model_vector(self) -> np.ndarray:
        """Packed float64 vector for the compiled kernels, shape (7,) (read-only, cached)."""
        return _model_vector(self)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@lru_cache(maxsize=1024)
def _model_vector(p: ValveParams) -> np.ndarray:
    v = np.array([p.inertia, p.motor_constant, p.resistance, p.friction, p.supply_voltage, p.deadband,
                  p.moving_threshold], dtype=np.float64)
    v.setflags(write=False)
    return v


def command_to_setpoint_rad(command_ma: np.ndarray | float):
    """Desired position for a 4-20 mA command, rad (eq. 12)."""
    return (np.asarray(command_ma, dtype=np.float64) - COMMAND_MIN_MA) / COMMAND_SPAN_MA * FULL_STROKE_RAD


def setpoint_to_command_ma(setpoint_rad: np.ndarray | float):
    """Inverse of eq. 12: the command that asks for ``setpoint_rad``, mA."""
    return COMMAND_MIN_MA + np.asarray(setpoint_rad, dtype=np.float64) / FULL_STROKE_RAD * COMMAND_SPAN_MA


# -- compiled kernels ----------------------------------------------------------------------------


@njit(cache=True, fastmath=FASTMATH, inline="always")
def steady_speed_at(b, k, r, vu):
    """Steady-state speed at full voltage, rad/s (eq. 18)."""
    return vu * k / (k * k + b * r)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def eol_friction_at(k, r, vu, omega_min):
    """Friction at which eq. 19 trips: eq. 18 solved for b at omega_ss = omega_min."""
    return (vu * k / omega_min - k * k) / r


@njit(cache=True, fastmath=FASTMATH, inline="always")
def eq26_life(p0, p1, p2, b, w):
    """RUL at full motion from the surrogate's coefficients (eq. 26), s."""
    return (p0 + p1 * b + p2 * b * b) / w


@njit(cache=True, fastmath=FASTMATH, inline="always")
def drive_voltage(theta: float, theta_d: float, deadband: float, supply_voltage: float) -> float:
    """Positioner output voltage (eqs. 13-14)."""
    e = theta_d - theta
    if e > deadband:
        return supply_voltage
    if e < -deadband:
        return -supply_voltage
    return 0.0


@njit(cache=True, fastmath=FASTMATH)
def _segment(theta, omega, w_inf, tau, h):
    """Exact solution of omega' = (w_inf - omega)/tau, theta' = omega over h.

    Returns (theta, omega, integral of omega^2 over h).
    """
    return _segment_e(theta, omega, w_inf, tau, h, -math.expm1(-h / tau))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _segment_e(theta, omega, w_inf, tau, h, one_e):
    """``_segment`` with 1 - exp(-h/tau) given (shared by every substep of a sample)."""
    e = 1.0 - one_e
    d = omega - w_inf
    theta_new = theta + w_inf * h + d * tau * one_e
    omega_new = w_inf + d * e
    int_w2 = w_inf * w_inf * h + 2.0 * w_inf * d * tau * one_e + 0.5 * d * d * tau * (1.0 - e * e)
    return theta_new, omega_new, int_w2


@njit(cache=True, fastmath=FASTMATH)
def _crossing_time(theta0, omega0, w_inf, tau, boundary, h):
    """Time s in (0, h] at which the exact trajectory reaches ``boundary``.

    The caller guarantees the trajectory ends past the boundary. theta(s) has at most one
    extremum, so the bracket starts after it when the motion first turns away.
    """
    d = omega0 - w_inf
    lo = 0.0
    if w_inf != 0.0:
        ratio = -d / w_inf
        if ratio > 1.0:
            s_ext = tau * math.log(ratio)
            if s_ext < h:
                lo = s_ext
    hi = h

    def g(s):
        return theta0 + w_inf * s + d * tau * (-math.expm1(-s / tau)) - boundary

    g_lo = g(lo)
    g_hi = g(hi)
    if g_lo == 0.0:
        return lo
    if g_hi == g_lo:
        return hi
    s = lo + (hi - lo) * g_lo / (g_lo - g_hi)
    for _ in range(40):
        gs = g(s)
        if gs == 0.0:
            break
        if (gs < 0.0) == (g_lo < 0.0):
            lo = s
            g_lo = gs
        else:
            hi = s
        slope = w_inf + d * math.exp(-s / tau)
        s_new = s - gs / slope if slope != 0.0 else 0.5 * (lo + hi)
        if not (lo < s_new < hi):
            s_new = 0.5 * (lo + hi)
        if abs(s_new - s) <= 1e-15 * (1.0 + h):
            s = s_new
            break
        s = s_new
    return s


@njit(cache=True, fastmath=FASTMATH)
def advance(theta, omega, friction, resistance, theta_d, h, model):
    """Advance positioner and motor over ``h`` seconds with the set-point held; see advance_e."""
    tau = model[M_INERTIA] / (friction + model[M_MOTOR_CONSTANT] ** 2 / resistance)
    return advance_e(theta, omega, friction, resistance, theta_d, h, model, -math.expm1(-h / tau))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def advance_e(theta, omega, friction, resistance, theta_d, h, model, one_e_h):
    """Advance positioner and motor over ``h`` seconds with the set-point held.

    Each piece between positioner switchings is solved exactly (the motor is linear while
    the voltage is constant) and the switching instants are located by root finding, so the
    result does not depend on how a sample period is cut into substeps.

    Returns (theta, omega, integral of omega^2, integral of Vm*(Vm - K*omega)) over h; the
    last is R times the electrical energy, the driver of resistance wear (eq. 17).
    ``one_e_h`` is 1 - exp(-h/tau) for this friction and resistance.
    """
    inertia = model[M_INERTIA]
    k = model[M_MOTOR_CONSTANT]
    vu = model[M_SUPPLY_VOLTAGE]
    db = model[M_DEADBAND]
    c = friction + k * k / resistance
    tau = inertia / c
    lower = theta_d - db
    upper = theta_d + db
    vm = drive_voltage(theta, theta_d, db, vu)
    remaining = h
    int_w2 = 0.0
    int_vi = 0.0
    whole = True  # the first piece spans all of h: its exponential is given
    for _ in range(8):
        w_inf = k * vm / (resistance * c)
        if whole:
            th1, om1, w2 = _segment_e(theta, omega, w_inf, tau, remaining, one_e_h)
        else:
            th1, om1, w2 = _segment(theta, omega, w_inf, tau, remaining)
        boundary = 0.0
        next_vm = vm
        crossed = False
        if vm > 0.0:
            if th1 >= lower:
                crossed, boundary, next_vm = True, lower, 0.0
        elif vm < 0.0:
            if th1 <= upper:
                crossed, boundary, next_vm = True, upper, 0.0
        else:
            if th1 > upper:
                crossed, boundary, next_vm = True, upper, -vu
            elif th1 < lower:
                crossed, boundary, next_vm = True, lower, vu
        if not crossed:
            int_w2 += w2
            int_vi += vm * (vm * remaining - k * (th1 - theta))
            return th1, om1, int_w2, int_vi
        s = _crossing_time(theta, omega, w_inf, tau, boundary, remaining)
        th_s, om_s, w2_s = _segment(theta, omega, w_inf, tau, s)
        int_w2 += w2_s
        int_vi += vm * (vm * s - k * (boundary - theta))
        theta = boundary
        omega = om_s
        remaining -= s
        vm = next_vm
        whole = False
        if remaining <= 0.0:
            return theta, omega, int_w2, int_vi
    # Persistent chattering (not reached with a deadband wider than the coasting distance):
    # finish the interval with the last voltage.
    w_inf = k * vm / (resistance * c)
    th1, om1, w2 = _segment(theta, omega, w_inf, tau, remaining)
    int_w2 += w2
    int_vi += vm * (vm * remaining - k * (th1 - theta))
    return th1, om1, int_w2, int_vi


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _worn_friction(b, w, int_w2):
    """Friction after one substep of eq. 16 at wear rate ``w``: b * exp(w * integral omega^2)."""
    # a sigma point far out in log w_b must not overflow b: at most +10% per substep
    g = min(w * int_w2, 0.1)
    # exp(g) - 1 by its series when tiny (the usual case: g ~ 1e-5 per sample)
    return b * (1.0 + g * (1.0 + 0.5 * g * (1.0 + g / 3.0))) if abs(g) < 1e-4 else b * math.exp(g)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def lumped_transition(state, theta_d, dt, n_sub, model, out):
    """Lumped-damage model over one sample period: state [theta, omega, b, log w_b] -> out.

    Resistance is held at its nominal value and b absorbs both wear modes; w_b is constant
    (it changes only through process noise in the filter, which estimates its logarithm). Friction grows by eq. 16,
    integrated exactly for each substep: b <- b * exp(w_b * integral omega^2); the motor's
    time constant is taken at the friction of the sample's start (b changes by ~1e-5 a sample).
    Returns the moving time of the trajectory: the substeps that end with |omega| above the
    model's moving threshold, s.
    """
    theta, omega, b, moving_s = lumped_step(state[0], state[1], state[2], state[3], theta_d, dt, n_sub, model)
    out[0] = theta
    out[1] = omega
    out[2] = b
    out[3] = state[3]
    return moving_s


@njit(cache=True, fastmath=FASTMATH, inline="always")
def lumped_step(theta, omega, b, log_w_b, theta_d, dt, n_sub, model):
    """``lumped_transition`` on scalars: returns (theta, omega, b, moving time s) after dt.

    (The filter calls this form: a row view of an array costs two atomic reference-count
    updates, more than the arithmetic of a sample without a switching.)
    """
    w = math.exp(log_w_b)
    r = model[M_RESISTANCE]
    h = dt / n_sub
    tau = model[M_INERTIA] / (b + model[M_MOTOR_CONSTANT] ** 2 / r)
    one_e = -math.expm1(-h / tau)
    b_motor = b
    threshold = model[M_MOVING_THRESHOLD]
    moving_s = 0.0
    for _ in range(n_sub):
        theta, omega, int_w2, _ = advance_e(theta, omega, b_motor, r, theta_d, h, model, one_e)
        if abs(omega) > threshold:
            moving_s += h
        b = _worn_friction(b, w, int_w2)
    return theta, omega, b, moving_s


@njit(cache=True, fastmath=FASTMATH, inline="always")
def lumped_step_shared(theta, omega, b, log_w_b, log_w_lo, log_w_hi, theta_d, dt, n_sub, model):
    """``lumped_step`` of a state and of the two states that differ from it only in log w_b
    (``log_w_lo``, ``log_w_hi``): returns (theta, omega, b, b_lo, b_hi, moving time s).

    The wear rate does not act on the motion over a sample (the motor runs at the friction of
    the sample's start), so one trajectory serves all three; each result equals ``lumped_step``
    of its own state.
    """
    b_lo = b
    b_hi = b
    w = math.exp(log_w_b)
    w_lo = math.exp(log_w_lo)
    w_hi = math.exp(log_w_hi)
    r = model[M_RESISTANCE]
    h = dt / n_sub
    tau = model[M_INERTIA] / (b + model[M_MOTOR_CONSTANT] ** 2 / r)
    one_e = -math.expm1(-h / tau)
    b_motor = b
    threshold = model[M_MOVING_THRESHOLD]
    moving_s = 0.0
    for _ in range(n_sub):
        theta, omega, int_w2, _ = advance_e(theta, omega, b_motor, r, theta_d, h, model, one_e)
        if abs(omega) > threshold:
            moving_s += h
        b = _worn_friction(b, w, int_w2)
        b_lo = _worn_friction(b_lo, w_lo, int_w2)
        b_hi = _worn_friction(b_hi, w_hi, int_w2)
    return theta, omega, b, b_lo, b_hi, moving_s


@njit(cache=True, fastmath=FASTMATH)
def full_transition(theta, omega, b, r, w_b, w_r, theta_d, dt, n_sub, model):
    """Full model with friction and resistance wear over one sample period (eqs. 5-17).

    Returns (theta, omega, b, R). Resistance grows by eq. 17 written for R^2:
    d(R^2)/dt = 2 w_R Vm (Vm - K omega), exact for each switching piece.
    """
    h = dt / n_sub
    for _ in range(n_sub):
        theta, omega, int_w2, int_vi = advance(theta, omega, b, r, theta_d, h, model)
        b = b * math.exp(w_b * int_w2)
        if w_r != 0.0:
            r = math.sqrt(r * r + 2.0 * w_r * int_vi)
    return theta, omega, b, r


def substeps_for(dt: float, max_substep_s: float) -> int:
    """Number of equal substeps so that none is longer than ``max_substep_s``."""
    return max(1, int(math.ceil(dt / max_substep_s - 1e-9)))
