"""Simulator: determinism, usage profiles, truth bookkeeping."""

import numpy as np
import pytest

from prognostics import ValveModelError, ValveParams
from prognostics.simulate import Scenario, paper_scenarios, simulate
from prognostics.valve import command_to_setpoint_rad

P = ValveParams()


def test_same_seed_same_run_different_seed_different_run():
    sc = Scenario("d", 1e-3, 0.0, 0.6, duration_s=300.0)
    a = simulate(sc, P, rng=np.random.default_rng(5))
    b = simulate(sc, P, rng=np.random.default_rng(5))
    c = simulate(sc, P, rng=np.random.default_rng(6))
    np.testing.assert_array_equal(a.telemetry.position_deg, b.telemetry.position_deg)
    assert not np.array_equal(a.telemetry.position_deg, c.telemetry.position_deg)


@pytest.mark.parametrize("target", [1.0, 0.75, 0.5, 0.25])
def test_profile_reaches_its_target_moving_fraction(target):
    sim = simulate(Scenario("f", 0.0, 0.0, target, duration_s=4000.0), P, rng=np.random.default_rng(1))
    achieved = sim.truth.moving.mean()
    assert achieved == pytest.approx(target * 0.96, abs=0.06)  # ~4% of each move is the final coast


def test_commands_are_4_to_20_ma_and_telemetry_is_noisy_position():
    sim = simulate(Scenario("c", 1e-3, 0.0, 0.8, duration_s=200.0), P, rng=np.random.default_rng(2))
    tel, truth = sim.telemetry, sim.truth
    assert tel.command_ma.min() >= 4.0 and tel.command_ma.max() <= 20.0
    resid = tel.position_deg - np.degrees(truth.position_rad)
    assert np.std(resid) == pytest.approx(P.position_noise, rel=0.1)
    settled = np.abs(command_to_setpoint_rad(tel.command_ma) - truth.position_rad) <= P.deadband + 1e-9
    assert settled.mean() > 0.1
    np.testing.assert_allclose(np.diff(tel.t_s), 0.1)


def test_runs_to_eol_and_both_wear_modes_act():
    sc = paper_scenarios(P)["combined75"]
    sim = simulate(sc, P, rng=np.random.default_rng(3))
    truth = sim.truth
    assert truth.eol_s == pytest.approx(sim.telemetry.t_s[-1])
    assert truth.steady_speed[-1] < P.min_steady_speed <= truth.steady_speed[-2]
    assert truth.friction[-1] > 1.1 * P.friction and truth.resistance[-1] > 1.1 * P.resistance
    np.testing.assert_allclose(truth.steady_speed, P.steady_speed(truth.lumped_friction), rtol=1e-12)


def test_scenario_validation():
    with pytest.raises(ValveModelError, match="moving_fraction"):
        Scenario("x", 1e-3, 0.0, 0.0)
    with pytest.raises(ValveModelError, match="wear rates must be non-negative"):
        Scenario("x", -1.0, 0.0, 1.0)
