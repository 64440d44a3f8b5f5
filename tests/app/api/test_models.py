"""PUT/GET /models: validation of physics, versioning, refits, and surrogate serving."""

from __future__ import annotations

import pytest
from prognostics import FilterTuning, ValveParams

from app.worker import run_once
from tests.app.conftest import API, model_body
from tests.app.stored import jobs_of


def test_create_then_get(client, db):
    response = client.put(f"{API}/models/m1", json=model_body())
    assert response.status_code == 201
    created = response.json()
    assert created["version"] == 1
    assert created["surrogate"]["status"] == "pending"
    assert created["serving_surrogate_version"] is None
    got = client.get(f"{API}/models/m1").json()
    for field, value in ValveParams().as_dict().items():
        assert got[field] == value
    assert got["tuning"] == FilterTuning().as_dict()
    with db.read() as session:
        jobs = [(j.model_version, j.status) for j in jobs_of(session, "m1")]
    assert jobs == [(1, "queued")]


def test_worker_makes_the_surrogate_ready(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    assert run_once(db) is not None
    assert run_once(db) is None  # queue drained
    surrogate = client.get(f"{API}/models/m1").json()["surrogate"]
    assert surrogate["status"] == "ready"
    assert len(surrogate["coefficients"]) == 3
    assert 0 <= surrogate["max_rel_error"] < 0.02
    assert set(surrogate["domain"]) == {"friction_min", "friction_max", "wear_min", "wear_max"}


def test_unknown_model_is_404(client):
    response = client.get(f"{API}/models/nope")
    assert response.status_code == 404
    assert "'nope'" in response.json()["detail"]


def test_moving_threshold_is_optional(client):
    body = model_body()
    del body["moving_threshold"]
    assert client.put(f"{API}/models/m1", json=body).status_code == 201
    assert client.get(f"{API}/models/m1").json()["moving_threshold"] == ValveParams().moving_threshold


@pytest.mark.parametrize("field, value", [
    ("inertia", -1.0), ("resistance", 0.0), ("deadband", 1.0), ("min_steady_speed", 5.0),
    ("moving_threshold", 0.0),
])
def test_invalid_physics_is_422_naming_field_and_value(client, field, value):
    response = client.put(f"{API}/models/m1", json=model_body(**{field: value}))
    assert response.status_code == 422, response.text
    error = response.json()["errors"][0]
    assert error["loc"] == ["body", field]
    assert field in error["msg"] and repr(value) in error["msg"]
    assert client.get(f"{API}/models/m1").status_code == 404


def test_missing_field_and_unknown_tuning_are_422(client):
    body = model_body()
    del body["inertia"]
    assert client.put(f"{API}/models/m1", json=body).status_code == 422
    response = client.put(f"{API}/models/m1", json=model_body(tuning={"gap_sec": 1.0}))
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "tuning", "gap_sec"]
    response = client.put(f"{API}/models/m1", json=model_body(tuning={"gap_s": -1.0}))
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "tuning", "gap_s"]
    assert "-1.0" in response.json()["detail"]


def test_same_content_does_not_bump_version(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    response = client.put(f"{API}/models/m1", json=model_body())
    assert response.status_code == 200
    assert response.json()["version"] == 1
    with db.read() as session:
        assert len(jobs_of(session, "m1")) == 1


def test_change_bumps_version_and_previous_surrogate_serves_until_ready(registered, db, samples):
    client = registered
    run_once(db)
    changed = client.put(f"{API}/models/m1", json=model_body(friction=1.1)).json()
    assert changed["version"] == 2
    assert changed["friction"] == 1.1
    assert changed["surrogate"]["status"] == "pending"
    assert changed["serving_surrogate_version"] == 1
    # a batch now is filtered with version 2 physics but the version 1 surrogate
    prognosis = client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 200).body()).json()["prognosis"]
    assert (prognosis["model_version"], prognosis["surrogate_version"]) == (2, 1)
    assert run_once(db) is not None
    model = client.get(f"{API}/models/m1").json()
    assert model["surrogate"]["status"] == "ready"
    assert model["serving_surrogate_version"] == 2
    prognosis = client.post(f"{API}/valves/v1/telemetry", json=samples.slice(200, 400).body()).json()["prognosis"]
    assert prognosis["surrogate_version"] == 2


def test_tuning_only_change_reuses_the_fit(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    run_once(db)
    changed = client.put(f"{API}/models/m1", json=model_body(tuning={"gap_s": 1.0})).json()
    assert changed["version"] == 2
    assert changed["tuning"]["gap_s"] == 1.0
    assert changed["surrogate"]["status"] == "ready"
    assert changed["serving_surrogate_version"] == 2
    assert run_once(db) is None


def test_rapid_changes_supersede_unfitted_versions(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/models/m1", json=model_body(friction=1.1))
    client.put(f"{API}/models/m1", json=model_body(friction=1.2))
    while run_once(db) is not None:
        pass
    with db.read() as session:
        statuses = [(j.model_version, j.status) for j in jobs_of(session, "m1")]
    assert statuses == [(1, "superseded"), (2, "superseded"), (3, "done")]
    model = client.get(f"{API}/models/m1").json()
    assert model["version"] == 3 and model["surrogate"]["status"] == "ready"
    assert model["serving_surrogate_version"] == 3
