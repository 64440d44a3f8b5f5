"""Algorithm 1 and the eq. 26 fit against direct simulation."""

from dataclasses import replace

import numpy as np
import pytest

from prognostics import (
    FilterTuning, SurrogateDomain, SurrogateFit, ValveModelError, ValveParams, fit_surrogate, initial_estimate, predict,
)
from prognostics.rul import quasi_steady_life_integral, wear_rate_for_life
from prognostics.surrogate import DOMAIN_LIFE_MOTION_S, default_domain, simulate_to_eol

P = ValveParams()
MODEL = P.model_vector()


@pytest.mark.parametrize("b", [0.6, 1.0, 1.5, 1.79])
@pytest.mark.parametrize("w", [1e-5, 1e-3, 5e-2])
def test_algorithm1_matches_the_closed_form_quasi_steady_life(b, w):
    rul = simulate_to_eol(b, w, MODEL, P.min_steady_speed, 1e15)
    expected = quasi_steady_life_integral(P, np.array([b]))[0] / w
    assert rul == pytest.approx(expected, rel=1e-3)


def test_algorithm1_edges():
    assert simulate_to_eol(P.eol_friction + 0.01, 1e-3, MODEL, P.min_steady_speed, 1e9) == 0.0
    assert simulate_to_eol(1.0, 0.0, MODEL, P.min_steady_speed, 1e9) == 1e9
    assert simulate_to_eol(1.0, -1e-3, MODEL, P.min_steady_speed, 1e9) == 1e9


@pytest.fixture(scope="module")
def fit() -> SurrogateFit:
    return fit_surrogate(P)


def test_fit_is_accurate_at_points_not_used_in_the_fit(fit):
    assert fit.success, fit.message
    assert fit.max_rel_error <= 0.02
    assert fit.rms_rel_error <= fit.max_rel_error
    assert fit.points_checked > 0 and fit.points_fit > 0
    assert fit.fit_time_s < 30.0


def test_fit_against_fresh_random_simulations(fit):
    rng = np.random.default_rng(4)
    d = fit.domain
    b = rng.uniform(d.friction_min, d.friction_max * 0.999, 40)
    w = np.exp(rng.uniform(np.log(d.wear_min), np.log(d.wear_max), 40))
    direct = np.array([simulate_to_eol(bi, wi, MODEL, P.min_steady_speed, 1e15) for bi, wi in zip(b, w)])
    rel = np.abs(fit.rul_full_motion_s(b, w) - direct) / np.maximum(direct, 1e-9)
    assert np.max(rel[direct > 1.0]) < 0.02


def test_fit_round_trips_and_reports_progress():
    calls = []
    small = fit_surrogate(P, n_friction=5, n_wear=3, progress=lambda d, t: calls.append((d, t)))
    assert calls[-1][0] == calls[-1][1]
    assert SurrogateFit.from_dict(small.to_dict()) == small


def test_invalid_domain_raises():
    with pytest.raises(ValveModelError, match="domain"):
        fit_surrogate(P, domain=SurrogateDomain(2.0, 1.0, 1e-6, 1e-3))


# a slow, heavy 12 V valve (family type1515-01): 0.10 rad/s new, wearing out after 1.4 usage
# hours at a wear rate above 0.1 s/rad^2
SLOW = ValveParams(inertia=0.0279, motor_constant=0.0957, resistance=19.9, friction=0.551, supply_voltage=12.0,
                   deadband=0.0331, min_steady_speed=0.0264, position_noise=0.389, moving_threshold=0.01)


@pytest.mark.parametrize("params", [P, SLOW], ids=["default", "slow-heavy"])
def test_the_default_domain_spans_the_lives_it_names(params):
    d = default_domain(params)
    model = params.model_vector()
    longest, shortest = DOMAIN_LIFE_MOTION_S
    assert simulate_to_eol(params.friction, d.wear_min, model, params.min_steady_speed, 1e15) == pytest.approx(longest, rel=0.01)
    assert simulate_to_eol(params.friction, d.wear_max, model, params.min_steady_speed, 1e15) == pytest.approx(shortest, rel=0.01)
    assert (d.friction_min, d.friction_max) == (0.5 * params.friction, params.eol_friction)


def test_a_slow_heavy_valve_is_predicted_from_eq26_as_algorithm1_would():
    tuning = FilterTuning().resolve(SLOW)
    rate = wear_rate_for_life(SLOW, 4000.0)
    assert rate > 0.1  # beyond the fixed range of rates the domain once had
    est = replace(initial_estimate(SLOW, tuning, friction=1.3 * SLOW.friction, wear_rate=rate), samples=1000)
    fitted = predict(SLOW, tuning, fit_surrogate(SLOW), est)
    direct = predict(SLOW, tuning, None, est)  # Algorithm 1 for every draw
    assert fitted.in_domain
    for level in ("p05", "p50", "p95"):
        assert getattr(fitted.rul_s, level) == pytest.approx(getattr(direct.rul_s, level), rel=2e-3)
