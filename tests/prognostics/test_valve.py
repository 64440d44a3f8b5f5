"""Actuator model: parameters, eqs. 12-19, and the integrator against direct simulation."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import ValveModelError, ValveParams
from prognostics.valve import (
    advance,
    command_to_setpoint_rad,
    drive_voltage,
    full_transition,
    lumped_step,
    lumped_step_shared,
    lumped_transition,
    setpoint_to_command_ma,
)

P = ValveParams()
MODEL = P.model_vector()


def euler_reference(theta, omega, b, theta_d, duration, h, params=P):
    """Explicit Euler on eqs. 5-14 with step h (the oracle, and the wrong scheme when h is large)."""
    k, r, j = params.motor_constant, params.resistance, params.inertia
    thetas, omegas = [], []
    for _ in range(int(round(duration / h))):
        vm = drive_voltage(theta, theta_d, params.deadband, params.supply_voltage)
        i = (vm - k * omega) / r  # eqs. 10-11
        alpha = (k * i - b * omega) / j  # eqs. 7-9
        theta, omega = theta + h * omega, omega + h * alpha
        thetas.append(theta)
        omegas.append(omega)
    return np.array(thetas), np.array(omegas)


def lumped_trajectory(theta_d_seq, dt, n_sub, b=1.0, w=0.0):
    s = np.array([0.0, 0.0, b, w])
    out = np.empty(4)
    traj = []
    for thd in theta_d_seq:
        lumped_transition(s, thd, dt, n_sub, MODEL, out)
        s = out.copy()
        traj.append(s.copy())
    return np.array(traj)


def square_command(n, dt=0.1, period_s=12.0, lo=0.2, hi=1.3):
    t = np.arange(n) * dt
    return np.where((t % period_s) < period_s / 2, hi, lo)


def test_default_parameters_describe_a_few_second_stroke():
    assert 3.0 < (math.pi / 2) / P.nominal_steady_speed < 6.0
    assert P.time_constant_s < 0.05
    assert P.steady_speed(P.eol_friction) == pytest.approx(P.min_steady_speed, rel=1e-12)
    assert P.max_stroke_time_s == pytest.approx((math.pi / 2) / P.min_steady_speed)


@pytest.mark.parametrize(("field", "value", "fragment"), [
    ("inertia", 0.0, "inertia must be positive, was 0.0"),
    ("resistance", -1.0, "resistance must be positive, was -1.0"),
    ("deadband", 1.0, "deadband must be in [0, pi/4) rad, was 1.0"),
    ("friction", float("nan"), "friction must be finite"),
    ("min_steady_speed", 5.0, "min_steady_speed must be below the nominal steady speed"),
])
def test_invalid_parameters_name_field_and_value(field, value, fragment):
    with pytest.raises(ValveModelError, match=None) as exc:
        ValveParams(**{field: value})
    assert fragment in str(exc.value)
    assert exc.value.field == field
    assert repr(exc.value.value) == repr(value)  # repr: nan == nan


def test_command_mapping_eq12_round_trips():
    assert command_to_setpoint_rad(4.0) == 0.0
    assert command_to_setpoint_rad(20.0) == pytest.approx(math.pi / 2)
    assert setpoint_to_command_ma(command_to_setpoint_rad(12.3)) == pytest.approx(12.3)


def test_full_voltage_reaches_eq18_steady_speed():
    theta, omega, _, _ = advance(0.0, 0.0, P.friction, P.resistance, 10.0, 2.0, MODEL)
    assert omega == pytest.approx(P.nominal_steady_speed, rel=1e-9)


def test_halving_the_substep_moves_the_trajectory_less_than_1e_3_rad():
    cmd = square_command(600)
    a = lumped_trajectory(cmd, 0.1, 10)
    b = lumped_trajectory(cmd, 0.1, 20)
    c = lumped_trajectory(cmd, 0.1, 1)
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 1e-3
    assert np.max(np.abs(a[:, 0] - c[:, 0])) < 1e-3  # exact pieces: even one substep is right


def test_matches_direct_simulation_with_tiny_euler_steps():
    """A stroke into the deadband and the coast, against explicit Euler at 1e-5 s."""
    ref_theta, ref_omega = euler_reference(0.1, 0.0, P.friction, 0.9, 3.0, 1e-5)
    theta, omega = 0.1, 0.0
    ours = []
    for _ in range(30):
        theta, omega, _, _ = advance(theta, omega, P.friction, P.resistance, 0.9, 0.1, MODEL)
        ours.append(theta)
    ref_at_samples = ref_theta[np.arange(1, 31) * 10_000 - 1]
    assert np.max(np.abs(np.array(ours) - ref_at_samples)) < 1e-3


def test_no_limit_cycle_inside_the_deadband():
    hold = np.full(400, 0.8)
    traj = lumped_trajectory(hold, 0.1, 10)
    settled = traj[100:]
    assert np.all(np.abs(settled[:, 1]) < 1e-9)  # it stops and stays stopped
    assert np.ptp(settled[:, 0]) < 1e-12
    assert abs(settled[-1, 0] - 0.8) <= P.deadband
    # explicit Euler at the sample period never settles (0.1 s is 5 time constants: it rings
    # around the set-point and grows)
    with np.errstate(over="ignore", invalid="ignore"):
        _, omega_euler = euler_reference(0.0, 0.0, P.friction, 0.8, 40.0, 0.1)
        tail = omega_euler[100:]
        assert not np.all(np.abs(tail) < 1e-3)


def test_friction_wear_eq16_grows_only_while_moving():
    moving = lumped_trajectory(square_command(300), 0.1, 10, w=1e-3)
    still = lumped_trajectory(np.zeros(300), 0.1, 10, w=1e-3)
    assert moving[-1, 2] > 1.0 + 1e-4
    assert still[-1, 2] == pytest.approx(1.0, abs=1e-12)


def test_resistance_wear_eq17_matches_its_energy_integral():
    """d(R^2)/dt = 2 w_R Vm i R: over a constant-voltage run, R^2 grows by 2 w_R (Vu^2 T - Vu K dtheta)."""
    w_r = 1e-4
    theta, omega, b, r = full_transition(0.0, 0.0, 1.0, 10.0, 0.0, w_r, 100.0, 2.0, 200, MODEL)
    expected = 10.0**2 + 2 * w_r * (24.0**2 * 2.0 - 24.0 * P.motor_constant * theta)
    assert r**2 == pytest.approx(expected, rel=1e-4)
    assert b == 1.0


@settings(max_examples=40, deadline=None)
@given(theta0=st.floats(0.0, 1.5), theta_d=st.floats(0.0, 1.5), omega0=st.floats(-0.5, 0.5),
       b=st.floats(0.6, 3.0), n1=st.integers(1, 8))
def test_result_does_not_depend_on_substeps(theta0, theta_d, omega0, b, n1):
    s = np.array([theta0, omega0, b, 0.0])
    out1, out2 = np.empty(4), np.empty(4)
    lumped_transition(s, theta_d, 0.1, n1, MODEL, out1)
    lumped_transition(s, theta_d, 0.1, 3 * n1 + 1, MODEL, out2)
    assert abs(out1[0] - out2[0]) < 1e-6
    assert abs(out1[1] - out2[1]) < 1e-5


@settings(max_examples=60, deadline=None)
@given(theta0=st.floats(0.0, 1.5), theta_d=st.floats(0.0, 1.5), omega0=st.floats(-0.5, 0.5),
       b=st.floats(0.6, 3.0), log_w=st.floats(-14.0, -2.0), d_lo=st.floats(-6.0, 0.0), d_hi=st.floats(0.0, 6.0),
       n_sub=st.sampled_from([1, 2, 10]), dt=st.sampled_from([0.05, 0.1, 0.5]))
def test_one_trajectory_for_three_wear_rates_equals_three_transitions(theta0, theta_d, omega0, b, log_w, d_lo,
                                                                        d_hi, n_sub, dt):
    """The filter's shared propagation of the sigma points that differ only in log w_b (far out
    too: the +10% cap and the exp branch of the friction growth) against lumped_transition."""
    th, om, b0, b_lo, b_hi, moving = lumped_step_shared(theta0, omega0, b, log_w, log_w + d_lo, log_w + d_hi,
                                                        theta_d, dt, n_sub, MODEL)
    for lw, got_b in ((log_w, b0), (log_w + d_lo, b_lo), (log_w + d_hi, b_hi)):
        out = np.empty(4)
        ref_moving = lumped_transition(np.array([theta0, omega0, b, lw]), theta_d, dt, n_sub, MODEL, out)
        np.testing.assert_allclose([th, om, got_b], out[:3], rtol=1e-14, atol=1e-300)
        assert out[3] == lw
        assert moving == ref_moving
        assert lumped_step(theta0, omega0, b, lw, theta_d, dt, n_sub, MODEL) == (out[0], out[1], out[2], ref_moving)


@settings(max_examples=300, deadline=None)
@given(friction=st.floats(0.0, 50.0))
def test_steady_speed_of_one_friction_equals_the_array_form_bit_for_bit(friction):
    p = ValveParams()
    one = p.steady_speed_one(friction)
    assert type(one) is float
    assert one.hex() == float(p.steady_speed(friction)).hex() == float(p.steady_speed(np.float64(friction))).hex()
    assert p.steady_speed_one(np.float64(friction)).hex() == one.hex()
