"""Valve family draws: inside the documented envelope, named by their seed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import family
from prognostics.simulate import Scenario, simulate


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_every_drawn_type_is_inside_the_envelope(seed):
    vt = family.draw_family(1, seed)[0]
    p, s = vt.params, vt.scenario
    assert family.INERTIA_RANGE[0] <= p.inertia <= family.INERTIA_RANGE[1]
    assert family.MOTOR_CONSTANT_RANGE[0] <= p.motor_constant <= family.MOTOR_CONSTANT_RANGE[1]
    assert family.RESISTANCE_RANGE[0] <= p.resistance <= family.RESISTANCE_RANGE[1]
    assert family.FRICTION_RANGE[0] <= p.friction <= family.FRICTION_RANGE[1]
    assert p.supply_voltage in family.SUPPLY_VOLTAGES
    assert family.NOMINAL_SPEED_RANGE[0] <= p.nominal_steady_speed <= family.NOMINAL_SPEED_RANGE[1]
    share = p.min_steady_speed / p.nominal_steady_speed
    assert family.EOL_SPEED_SHARE_RANGE[0] <= share <= family.EOL_SPEED_SHARE_RANGE[1]
    assert family.DEADBAND_DEG_RANGE[0] <= math.degrees(p.deadband) <= family.DEADBAND_DEG_RANGE[1]
    assert family.POSITION_NOISE_DEG_RANGE[0] <= p.position_noise <= family.POSITION_NOISE_DEG_RANGE[1]
    assert family.MOVING_FRACTION_RANGE[0] <= s.moving_fraction <= family.MOVING_FRACTION_RANGE[1]
    assert s.sample_period_s in family.SAMPLE_PERIODS_S
    assert vt.wear_mode in family.WEAR_MODES
    assert (s.resistance_wear_rate == 0.0) == (vt.wear_mode == "friction")
    assert (s.friction_wear_rate == 0.0) == (vt.wear_mode == "resistance")


def test_a_seed_names_a_family():
    assert family.draw_family(5, 7) == family.draw_family(5, 7)
    assert family.draw_family(5, 7) != family.draw_family(5, 8)


def test_a_drawn_life_ends_within_the_envelope_of_usage_hours():
    vt = family.draw_family(1, 11)[0]
    sim = simulate(vt.scenario, vt.params, rng=np.random.default_rng(0))
    lo, hi = family.LIFE_USAGE_S_RANGE
    assert sim.truth.eol_s is not None
    # eq. 26's quasi-steady form ignores acceleration and settling: within 30% of the target
    assert sim.truth.eol_s == pytest.approx(vt.target_life_usage_s, rel=0.3)
    assert 0.7 * lo <= sim.truth.eol_s <= 1.3 * hi


@pytest.mark.parametrize("period", [0.1, 0.5])
def test_the_simulated_moving_fraction_is_stationary_over_a_life(period):
    """As the valve slows down, the share of moving samples stays at the target."""
    sim = simulate(Scenario("st", 2e-3, 0.0, 0.6, sample_period_s=period, max_substep_s=0.01),
                   rng=np.random.default_rng(2))
    moving = sim.truth.moving
    half = moving.size // 2
    assert sim.truth.steady_speed[-1] < 0.6 * sim.truth.steady_speed[0]
    assert np.mean(moving[:half]) == pytest.approx(0.6, abs=0.03)
    assert np.mean(moving[half:]) == pytest.approx(0.6, abs=0.03)
