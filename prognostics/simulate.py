"""Ground-truth simulation: the full model (friction and resistance wear) under a usage
profile, producing the telemetry a data logger would send and the truth to score against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from prognostics.errors import ValveModelError
from prognostics.valve import (
    DEG_PER_RAD,
    FULL_STROKE_RAD,
    M_DEADBAND,
    M_MOTOR_CONSTANT,
    M_SUPPLY_VOLTAGE,
    ValveParams,
    full_transition,
    setpoint_to_command_ma,
    steady_speed_at,
    substeps_for,
)

MIN_MOVE_RAD = math.radians(10.0)


@dataclass(frozen=True, slots=True)
class Scenario:
    """A usage profile and the true wear rates of one simulated valve.

    ``moving_fraction`` is the target share of usage time spent moving. The profile issues
    random set-point steps (at least 10 degrees, anywhere in the 0-90 degree range); once the
    valve has settled, it dwells for a random time: the idle time still owed for the share of
    moving samples to be the target, plus a zero-mean exponential part proportional to the
    move just made. The fraction stays at the target over the whole life, whatever the sample
    period and however the valve slows down. With f = 1 a new step follows each arrival at once.
    """

    name: str
    friction_wear_rate: float  # w_b, s/rad^2 (eq. 16)
    resistance_wear_rate: float  # w_R, ohm/(V A s) (eq. 17)
    moving_fraction: float = 1.0
    duration_s: float | None = None  # None: run to the true end of life
    sample_period_s: float = 0.1
    max_substep_s: float = 0.01
    max_duration_s: float = 400_000.0

    def __post_init__(self) -> None:
        if self.friction_wear_rate < 0 or self.resistance_wear_rate < 0:
            raise ValveModelError(
                f"wear rates must be non-negative, were {self.friction_wear_rate!r}, "
                f"{self.resistance_wear_rate!r}")
        if not 0.05 <= self.moving_fraction <= 1.0:
            raise ValveModelError(f"moving_fraction must be in [0.05, 1], was {self.moving_fraction!r}")
        if self.sample_period_s <= 0:
            raise ValveModelError(f"sample_period_s must be positive, was {self.sample_period_s!r}")
        if self.duration_s is not None and self.duration_s <= 0:
            raise ValveModelError(f"duration_s must be positive, was {self.duration_s!r}")


@dataclass(frozen=True, slots=True)
class Telemetry:
    """What a data logger reports: arrays of shape (n,)."""

    t_s: np.ndarray
    command_ma: np.ndarray
    position_deg: np.ndarray


@dataclass(frozen=True, slots=True)
class Truth:
    """The simulator's hidden state, arrays of shape (n,) aligned with the telemetry."""

    position_rad: np.ndarray
    speed_rad_s: np.ndarray
    friction: np.ndarray
    resistance: np.ndarray
    steady_speed: np.ndarray
    moving: np.ndarray
    lumped_friction: np.ndarray  # b * R / R0: the friction the lumped model should estimate
    lumped_wear_rate: np.ndarray  # w_b + w_R * b^2 / K^2: its wear rate (see rul.py)
    eol_s: float | None  # usage time at which eq. 19 trips; None if not reached


@dataclass(frozen=True, slots=True)
class Simulation:
    scenario: Scenario
    params: ValveParams
    telemetry: Telemetry
    truth: Truth
    extra: dict = field(default_factory=dict)


@njit(cache=True)
def _simulate_kernel(model, b0, r0, w_b, w_r, fraction, dt, n_sub, omega_min, moving_threshold,
                     targets, dwell_units, stop_at_eol, theta_out, omega_out, b_out, r_out, thd_out):
    """Closed-loop usage profile over the full model; returns (samples written, eol index).

    eol index is -1 when the threshold was not crossed within the arrays.
    """
    n = theta_out.shape[0]
    k_const = model[M_MOTOR_CONSTANT]
    vu = model[M_SUPPLY_VOLTAGE]
    db = model[M_DEADBAND]
    theta = targets[0]
    omega = 0.0
    b = b0
    r = r0
    move_idx = 1
    theta_d = targets[1]
    moving_phase = True
    move_start = 0.0
    dwell_left = 0.0
    eol_idx = -1
    moving_acc = 0.0  # sample time with |omega| above the threshold, in all and in this move
    idle_acc = 0.0
    move_moving = 0.0
    for i in range(n):
        t = i * dt
        theta_out[i] = theta
        omega_out[i] = omega
        b_out[i] = b
        r_out[i] = r
        thd_out[i] = theta_d
        if eol_idx < 0 and steady_speed_at(b, k_const, r, vu) < omega_min:
            eol_idx = i
            if stop_at_eol:
                return i + 1, eol_idx
        if abs(omega) > moving_threshold:
            moving_acc += dt
            move_moving += dt
        else:
            idle_acc += dt
        # the command in effect over (t, t + dt]: decide the next set-point at sample time
        if moving_phase:
            if abs(theta_d - theta) <= db and abs(omega) < moving_threshold:
                moving_phase = False
                # the idle time owed so that the share of moving samples stays at the target,
                # plus this move's random part (mean 0): stationary at any sample period
                ratio = (1.0 - fraction) / fraction
                owed = moving_acc * ratio - idle_acc
                unit = dwell_units[move_idx % dwell_units.shape[0]]
                dwell_left = max(0.0, owed + (unit - 1.0) * move_moving * ratio)
                move_moving = 0.0
        if not moving_phase:
            if dwell_left <= 1e-12:
                move_idx += 1
                theta_d = targets[move_idx % targets.shape[0]]
                moving_phase = True
                move_start = t
                thd_out[i] = theta_d
            else:
                dwell_left -= dt
        theta, omega, b, r = full_transition(theta, omega, b, r, w_b, w_r, theta_d, dt, n_sub, model)
    return n, eol_idx


def _draw_targets(rng: np.random.Generator, count: int) -> np.ndarray:
    """Random set-points in [0, 90] deg, each at least 10 deg from the previous one."""
    out = np.empty(count)
    out[0] = rng.uniform(0.0, FULL_STROKE_RAD)
    raw = rng.uniform(0.0, FULL_STROKE_RAD - 2 * MIN_MOVE_RAD, size=count)
    for i in range(1, count):
        # sample uniformly on the range minus a +-10 deg window around the previous target
        prev = out[i - 1]
        lo = max(0.0, prev - MIN_MOVE_RAD)
        hi = min(FULL_STROKE_RAD, prev + MIN_MOVE_RAD)
        x = raw[i] * (FULL_STROKE_RAD - (hi - lo)) / (FULL_STROKE_RAD - 2 * MIN_MOVE_RAD)
        out[i] = x if x < lo else x + (hi - lo)
    return out


def simulate(scenario: Scenario, params: ValveParams | None = None, *,
             rng: np.random.Generator) -> Simulation:
    """Run ``scenario`` on the full model; deterministic for a given generator state."""
    params = params or ValveParams()
    model = params.model_vector()
    dt = scenario.sample_period_s
    n_sub = substeps_for(dt, scenario.max_substep_s)
    horizon = scenario.duration_s if scenario.duration_s is not None else scenario.max_duration_s
    n = int(round(horizon / dt)) + 1
    n_moves = max(16, n // 10)
    targets = _draw_targets(rng, n_moves)
    dwell_units = rng.exponential(1.0, size=n_moves)
    noise = rng.standard_normal(n)
    theta = np.empty(n)
    omega = np.empty(n)
    b = np.empty(n)
    r = np.empty(n)
    thd = np.empty(n)
    count, eol_idx = _simulate_kernel(
        model, params.friction, params.resistance, scenario.friction_wear_rate,
        scenario.resistance_wear_rate, scenario.moving_fraction, dt, n_sub,
        params.min_steady_speed, params.moving_threshold, targets, dwell_units,
        scenario.duration_s is None, theta, omega, b, r, thd)
    sl = slice(0, count)
    theta, omega, b, r, thd = theta[sl], omega[sl], b[sl], r[sl], thd[sl]
    t = np.arange(count) * dt
    k = params.motor_constant
    telemetry = Telemetry(
        t_s=t,
        command_ma=setpoint_to_command_ma(thd),
        position_deg=theta * DEG_PER_RAD + params.position_noise * noise[:count],
    )
    truth = Truth(
        position_rad=theta,
        speed_rad_s=omega,
        friction=b,
        resistance=r,
        steady_speed=params.steady_speed(b, r),
        moving=np.abs(omega) > params.moving_threshold,
        lumped_friction=b * r / params.resistance,
        lumped_wear_rate=scenario.friction_wear_rate + scenario.resistance_wear_rate * b**2 / k**2,
        eol_s=float(t[eol_idx]) if eol_idx >= 0 else None,
    )
    return Simulation(scenario=scenario, params=params, telemetry=telemetry, truth=truth)


def paper_nominal_params() -> ValveParams:
    """The paper's nominal actuator: 24 V, b = 1 N m s/rad, R = 10 ohm, about 0.2 rad/s at full
    voltage when new, end of life when a 90-degree stroke takes four times as long (0.05 rad/s).
    K solves 24 K / (K^2 + 10) = 0.2; J gives a 0.01 s mechanical time constant."""
    k = (120.0 - math.sqrt(120.0**2 - 40.0)) / 2.0
    return ValveParams(inertia=0.01, motor_constant=k, resistance=10.0, friction=1.0, supply_voltage=24.0,
                       deadband=0.02, min_steady_speed=0.05, position_noise=0.2)


def paper_scenarios(params: ValveParams | None = None) -> dict[str, Scenario]:
    """The four scenarios of the paper's section 6 for ``params``.

    Wear rates are scaled so that the true end of life falls near 10,000 s of motion on any
    valve model: the lumped wear rate needed for that follows from eq. 26's quasi-steady form.
    """
    from prognostics.rul import wear_rate_for_life

    params = params or ValveParams()
    w_lumped = wear_rate_for_life(params, 10_000.0)
    return {
        "friction": Scenario("friction", *wear_rates(params, w_lumped, 1.0), 1.0),
        "resistance": Scenario("resistance", *wear_rates(params, w_lumped, 0.0), 1.0),
        "combined75": Scenario("combined75", *wear_rates(params, w_lumped, 0.5), 0.75),
        "combined50": Scenario("combined50", *wear_rates(params, w_lumped, 0.5), 0.5),
    }


def wear_rates(params: ValveParams, lumped_rate: float, friction_share: float) -> tuple[float, float]:
    """(w_b, w_R) whose lumped rate is ``lumped_rate`` when new, ``friction_share`` of it from
    friction wear: resistance wear maps to the lumped rate w_R b^2 / K^2 (see rul.py)."""
    k, b0 = params.motor_constant, params.friction
    return friction_share * lumped_rate, (1.0 - friction_share) * lumped_rate * k * k / (b0 * b0)
