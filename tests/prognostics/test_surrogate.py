"""Algorithm 1 and the eq. 26 fit against direct simulation."""

import numpy as np
import pytest

from prognostics import SurrogateDomain, SurrogateFit, ValveModelError, ValveParams, fit_surrogate
from prognostics.rul import quasi_steady_life_integral
from prognostics.surrogate import simulate_to_eol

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
