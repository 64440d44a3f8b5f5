"""The caches of library objects built from stored rows: each fit loaded once, the cache bounded."""

from __future__ import annotations

import pytest
from prognostics import ValveParams, fit_surrogate

from app.services import model_objects


@pytest.fixture
def fit_dict():
    return fit_surrogate(ValveParams(), n_friction=4, n_wear=2).to_dict()


@pytest.fixture(autouse=True)
def empty_cache(monkeypatch):
    monkeypatch.setattr(model_objects, "_FITS", type(model_objects._FITS)())


def test_a_fit_is_loaded_once(fit_dict):
    loads = []

    def load(i):
        loads.append(i)
        return fit_dict

    first = model_objects.surrogate_by_id(7, load)
    assert model_objects.surrogate_by_id(7, load) is first
    assert loads == [7]


def test_the_fit_cache_keeps_only_the_most_recently_used(monkeypatch, fit_dict):
    monkeypatch.setattr(model_objects, "FIT_CACHE_SIZE", 2)
    loads = []

    def load(i):
        loads.append(i)
        return fit_dict

    for i in (1, 2, 1, 3):  # 1 is used again before 3 arrives: 2 is the one dropped
        model_objects.surrogate_by_id(i, load)
    assert list(model_objects._FITS) == [1, 3]
    model_objects.surrogate_by_id(2, load)
    assert loads == [1, 2, 3, 2]
    assert len(model_objects._FITS) == 2


def test_physics_objects_follow_the_stored_json():
    params, tuning = model_objects.physics("m1", 1, ValveParams().as_dict(), {})
    assert params == ValveParams()
    edited, _ = model_objects.physics("m1", 1, {**ValveParams().as_dict(), "friction": 1.5}, {})
    assert edited.friction == 1.5  # same version, edited row: not the cached object


def test_the_first_estimate_is_the_library_s_and_built_once():
    from prognostics import FilterTuning, initial_estimate

    params, tuning = ValveParams(), FilterTuning().resolve(ValveParams())
    first = model_objects.first_estimate(params, tuning)
    assert first.to_dict() == initial_estimate(params, tuning).to_dict()
    assert model_objects.first_estimate(ValveParams(), FilterTuning().resolve(ValveParams())) is first
