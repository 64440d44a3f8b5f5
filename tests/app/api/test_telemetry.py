"""Telemetry ingestion: results match the library, stored batches replay exactly, every
bad-input rule is a 4xx naming field/index/problem with nothing changed, duplicates, 409s,
size limits and the atomic fleet endpoint."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
from prognostics import FilterTuning, SurrogateFit, ValveParams, ingest_and_predict_many, initial_estimate

from app.repositories import valve_models as models_repo
from app.repositories.samples import unpack
from app.schemas.prognosis import prognosis_document
from app.worker import run_once
from tests.app.conftest import API, model_body
from tests.app.stored import batches_of


def _library_prognosis(batches, surrogate):
    params, tuning = ValveParams(), FilterTuning()
    estimate = initial_estimate(params, tuning)
    for b in batches:  # as the service does: each batch filtered, predicted and its forecast recorded
        (result, prognosis), = ingest_and_predict_many(
            [(params, tuning, surrogate, estimate, b.t, b.command_ma, b.position_deg)])
        estimate = result.estimate
    return prognosis_document(prognosis, rul_cap_s=tuning.rul_cap_s)


def _serving_fit(db, model_id="m1"):
    with db.read() as session:
        row = models_repo.serving_surrogates(session, [model_id]).get(model_id)
        return SurrogateFit.from_dict(row.fit) if row else None


def _assert_same_prognosis(api: dict, lib: dict):
    for key, value in lib.items():
        if isinstance(value, dict):
            for sub, v in value.items():
                assert api[key][sub] == pytest.approx(v, rel=1e-12, abs=1e-300), (key, sub)
        elif isinstance(value, float):
            assert api[key] == pytest.approx(value, rel=1e-12), key
        else:
            assert api[key] == value, key


def _state(client, valve_id="v1"):
    valve = next(v for v in client.get(f"{API}/valves").json()["items"] if v["valve_id"] == valve_id)
    return valve["samples"], valve["batches"], valve["last_t"]


def test_batches_match_the_library_and_replay_exactly(registered, db, samples):
    run_once(db)
    batches = samples.slice(0, 1500).batches(500)
    for i, b in enumerate(batches):
        response = registered.post(f"{API}/valves/v1/telemetry", json=b.body(batch_id=f"b{i}"))
        assert response.status_code == 200, response.text
        assert response.json()["accepted"] == 500 and response.json()["duplicate"] is False
    api = registered.get(f"{API}/valves/v1/prognosis").json()
    assert api["valve_id"] == "v1" and api["model_version"] == 1 and api["surrogate_version"] == 1
    assert api["samples"] == 1500
    assert api["last_t"] == batches[-1].t[-1]
    _assert_same_prognosis(api, _library_prognosis(batches, _serving_fit(db)))
    with db.read() as session:
        stored = [(r.batch_id, r.n, r.t0, r.t1, unpack(r.t_s), unpack(r.command_ma), unpack(r.position_deg))
                  for r in batches_of(session, "v1")]
    assert [s[0] for s in stored] == ["b0", "b1", "b2"]
    for (_, n, t0, t1, t, u, y), b in zip(stored, batches, strict=True):
        assert (n, t0, t1) == (500, b.t[0], b.t[-1])
        np.testing.assert_array_equal(t, b.t)
        np.testing.assert_array_equal(u, b.command_ma)
        np.testing.assert_array_equal(y, b.position_deg)


def test_prognosis_has_the_contract_fields(registered, samples):
    registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 300).body())
    p = registered.get(f"{API}/valves/v1/prognosis").json()
    for key in ("valve_id", "model_version", "samples", "usage_time_s", "last_t", "converged", "status",
                "stroke_time_s", "in_domain"):
        assert key in p, key
    assert set(p["friction"]) >= {"mean", "std"} and set(p["wear_rate"]) >= {"mean", "std"}
    assert set(p["steady_speed"]) >= {"mean", "std"}
    assert set(p["moving_fraction"]) >= {"mean", "p05", "p95"}
    assert set(p["motion_share"]) >= {"mean", "p05", "p95"}
    for key in ("rul_s", "rul_full_motion_s", "eol_usage_s"):
        assert set(p[key]) >= {"mean", "p05", "p50", "p95"}, key
        assert p[key]["p05"] <= p[key]["p50"] <= p[key]["p95"]


def test_gap_is_not_usage_time(registered, samples):
    first, second = samples.slice(0, 500), samples.slice(500, 1000)
    shifted = type(second)(second.t + 3600.0, second.command_ma, second.position_deg)
    registered.post(f"{API}/valves/v1/telemetry", json=first.body())
    p = registered.post(f"{API}/valves/v1/telemetry", json=shifted.body()).json()["prognosis"]
    lib = _library_prognosis([first, shifted], None)
    assert p["usage_time_s"] == pytest.approx(lib["usage_time_s"], rel=1e-12)
    assert p["usage_time_s"] < 101.0  # ~100 s of samples, not the hour in between


# -- bad input: (name, mutate(body) -> body or raw bytes, status, loc, message fragment) ------------

def _set(field, index, value):
    def mutate(body):
        body[field][index] = value
        return body
    return mutate


def _replace(field, value):
    def mutate(body):
        body[field] = value
        return body
    return mutate


def _without(field):
    def mutate(body):
        del body[field]
        return body
    return mutate


def _raw(text):
    return lambda body: text.encode()


BAD_INPUTS = [
    ("unequal lengths", lambda b: {**b, "command_ma": b["command_ma"][:-1]}, 422, ["body", "command_ma"], "equal lengths"),
    ("empty", lambda b: {**b, "t": [], "command_ma": [], "position_deg": []}, 422, ["body", "t"], "at least 1"),
    ("t not increasing", lambda b: {**b, "t": b["t"][:10] + [b["t"][9]] + b["t"][11:]}, 422, ["body", "t", 10],
     "strictly increasing"),
    ("t decreasing", _set("t", 20, 0.0), 422, ["body", "t", 20], "strictly increasing"),
    ("command below 0 mA", _set("command_ma", 7, -0.5), 422, ["body", "command_ma", 7], "-0.5 mA is outside 0..24 mA"),
    ("command above 24 mA", _set("command_ma", 8, 24.5), 422, ["body", "command_ma", 8], "24.5 mA is outside 0..24 mA"),
    ("position too low", _set("position_deg", 3, -25.0), 422, ["body", "position_deg", 3], "-20..110"),
    ("position too high", _set("position_deg", 4, 115.0), 422, ["body", "position_deg", 4], "-20..110"),
    ("string sample", _set("position_deg", 5, "45"), 422, ["body", "position_deg", 5], "must be a number"),
    ("null sample", _set("command_ma", 6, None), 422, ["body", "command_ma", 6], "must be a number"),
    ("boolean sample", _set("t", 2, True), 422, ["body", "t", 2], "must be a number"),
    ("not an array", _replace("t", 5.0), 422, ["body", "t"], "array"),
    ("missing field", _without("position_deg"), 422, ["body", "position_deg"], "required"),
    ("unknown field", _replace("speed", [1.0]), 422, ["body", "speed"], "unknown field"),
    ("batch_id not a string", _replace("batch_id", 17), 422, ["body", "batch_id"], "batch_id"),
    ("NaN literal", _raw('{"t": [1.0, NaN], "command_ma": [4, 4], "position_deg": [0, 0]}'), 422, ["body"], "JSON"),
    ("infinite number", _raw('{"t": [1e999], "command_ma": [4], "position_deg": [0]}'), 422, ["body"], "JSON"),
    ("invalid JSON", _raw('{"t": [1.0,'), 422, ["body"], "JSON"),
    ("not an object", _raw("[1, 2, 3]"), 422, ["body"], "object"),
    ("empty body", _raw(""), 422, ["body"], "empty"),
]


@pytest.mark.parametrize("name, mutate, status, loc, fragment", BAD_INPUTS, ids=[c[0] for c in BAD_INPUTS])
def test_bad_batch_is_rejected_and_changes_nothing(registered, samples, name, mutate, status, loc, fragment):
    registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body(batch_id="ok"))
    before = _state(registered)
    body = mutate(samples.slice(100, 200).body(batch_id="bad"))
    content = body if isinstance(body, bytes) else orjson.dumps(body)
    response = registered.post(f"{API}/valves/v1/telemetry", content=content,
                               headers={"content-type": "application/json"})
    assert response.status_code == status, response.text
    error = response.json()["errors"][0]
    assert error["loc"] == loc
    assert fragment in error["msg"], error["msg"]
    assert _state(registered) == before
    # the rejected batch_id was not recorded: the corrected batch is accepted
    ok = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(100, 200).body(batch_id="bad"))
    assert ok.json()["accepted"] == 100 and not ok.json()["duplicate"]


def test_error_messages_carry_the_bad_value(registered, samples):
    body = samples.slice(0, 50).body()
    body["command_ma"][7] = 25.5
    msg = registered.post(f"{API}/valves/v1/telemetry", json=body).json()["detail"]
    assert msg == "command_ma[7] = 25.5 mA is outside 0..24 mA (not a reading of a 4-20 mA loop, even a faulty one)"


@pytest.mark.parametrize("overlap", [0, 1, 50], ids=["same start", "one sample back", "overlapping"])
def test_older_batch_is_409_and_changes_nothing(registered, samples, overlap):
    registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body())
    before = _state(registered)
    start = 0 if overlap == 0 else 100 - overlap
    response = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(start, start + 100).body())
    assert response.status_code == 409
    error = response.json()["errors"][0]
    assert error["loc"] == ["body", "t", 0] and "not after the last accepted sample" in error["msg"]
    assert _state(registered) == before


def test_duplicate_batch_id_is_counted_once(registered, samples):
    first = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body(batch_id="b-1"))
    again = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body(batch_id="b-1"))
    assert again.status_code == 200
    assert again.json()["duplicate"] is True and again.json()["accepted"] == 0
    assert again.json()["prognosis"] == first.json()["prognosis"]
    # the key identifies the batch: a retry of b-1 later (even with other content) is a duplicate
    later = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(100, 200).body(batch_id="b-1"))
    assert later.json()["duplicate"] is True
    assert _state(registered)[:2] == (100, 1)
    assert len(registered.get(f"{API}/valves/v1/history").json()["items"]) == 1


def test_batch_ids_are_per_valve(registered, samples):
    registered.put(f"{API}/valves/v2", json={"model_id": "m1"})
    a = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body(batch_id="x"))
    b = registered.post(f"{API}/valves/v2/telemetry", json=samples.slice(0, 100).body(batch_id="x"))
    assert not a.json()["duplicate"] and not b.json()["duplicate"]


def test_unknown_valve_is_404(client, samples):
    response = client.post(f"{API}/valves/ghost/telemetry", json=samples.slice(0, 10).body())
    assert response.status_code == 404
    assert response.json()["errors"][0]["loc"] == ["path", "valve_id"]
    assert "'ghost'" in response.json()["detail"]


def test_too_many_samples_is_413(make_client, samples):
    client = make_client(max_batch_samples=50)
    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/valves/v1", json={"model_id": "m1"})
    response = client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 51).body())
    assert response.status_code == 413
    assert "51 samples" in response.json()["detail"]
    assert client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 50).body()).status_code == 200


def test_default_batch_limit_is_100000(registered):
    n = 100_001
    t = (np.arange(n) * 0.1).tolist()
    body = {"t": t, "command_ma": [12.0] * n, "position_deg": [45.0] * n}
    response = registered.post(f"{API}/valves/v1/telemetry", json=body)
    assert response.status_code == 413
    assert "at most 100000" in response.json()["detail"]


def test_body_limit_is_413(make_client, samples):
    client = make_client(max_body_bytes=4096)
    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/valves/v1", json={"model_id": "m1"})
    big = samples.slice(0, 500).body()
    for path, body in ((f"{API}/valves/v1/telemetry", big),
                       (f"{API}/telemetry", {"batches": [{"valve_id": "v1", **big}]})):
        response = client.post(path, json=body)
        assert response.status_code == 413, path
        assert "4096" in response.json()["detail"]


# -- the fleet endpoint ----------------------------------------------------------------------------

@pytest.fixture
def fleet(registered):
    for vid in ("v2", "v3"):
        assert registered.put(f"{API}/valves/{vid}", json={"model_id": "m1", "site": "south"}).status_code == 201
    return registered


def _fleet_body(samples, spec):
    """spec: list of (valve_id, start, stop, batch_id)."""
    return {"batches": [{"valve_id": v, **samples.slice(a, b).body(**({"batch_id": bid} if bid else {}))}
                        for v, a, b, bid in spec]}


def test_fleet_batches_match_single_valve_posts(fleet, samples, db):
    run_once(db)
    body = _fleet_body(samples, [("v1", 0, 200, "a"), ("v2", 0, 300, None), ("v1", 200, 400, "b")])
    response = fleet.post(f"{API}/telemetry", json=body)
    assert response.status_code == 200, response.text
    out = response.json()
    assert out["accepted"] == 700 and out["duplicates"] == 0
    assert [(r["valve_id"], r["batch_id"], r["accepted"]) for r in out["results"]] == [
        ("v1", "a", 200), ("v2", None, 300), ("v1", "b", 200)]
    # the same telemetry through the single-valve endpoint on v3 gives the same prognosis
    for a, b in ((0, 200), (200, 400)):
        single = fleet.post(f"{API}/valves/v3/telemetry", json=samples.slice(a, b).body()).json()
    expected = {k: v for k, v in single["prognosis"].items() if k != "valve_id"}
    got = {k: v for k, v in out["results"][2]["prognosis"].items() if k != "valve_id"}
    assert got == expected
    assert fleet.get(f"{API}/valves/v1/prognosis").json()["samples"] == 400


@pytest.mark.parametrize("bad, status, loc", [
    (lambda b: b["batches"][1]["command_ma"].__setitem__(5, 25.0), 422, ["body", "batches", 1, "command_ma", 5]),
    (lambda b: b["batches"][1].__setitem__("valve_id", "bad id!"), 422, ["body", "batches", 1, "valve_id"]),
    (lambda b: b["batches"][1].__setitem__("valve_id", "ghost"), 404, ["body", "batches", 1, "valve_id"]),
    (lambda b: b["batches"][2]["t"].__setitem__(0, 0.0), 409, ["body", "batches", 2, "t", 0]),
], ids=["out of band", "bad valve id", "unknown valve", "stale within request"])
def test_one_bad_batch_rejects_the_whole_fleet_request(fleet, samples, bad, status, loc):
    body = _fleet_body(samples, [("v1", 0, 100, "a"), ("v2", 0, 100, "b"), ("v1", 100, 200, "c")])
    bad(body)
    response = fleet.post(f"{API}/telemetry", json=body)
    assert response.status_code == status, response.text
    assert response.json()["errors"][0]["loc"] == loc
    for vid in ("v1", "v2"):
        assert _state(fleet, vid) == (0, 0, None)


def test_fleet_request_against_stored_state(fleet, samples):
    fleet.post(f"{API}/valves/v2/telemetry", json=samples.slice(0, 100).body(batch_id="b"))
    body = _fleet_body(samples, [("v1", 0, 100, "a"), ("v2", 0, 100, "b"), ("v2", 100, 150, "b2"),
                                 ("v1", 100, 150, "a")])
    out = fleet.post(f"{API}/telemetry", json=body).json()
    assert [r["duplicate"] for r in out["results"]] == [False, True, False, True]
    assert out["accepted"] == 150 and out["duplicates"] == 2
    assert _state(fleet, "v1")[:2] == (100, 1)
    assert _state(fleet, "v2")[:2] == (150, 2)
    stale = _fleet_body(samples, [("v3", 0, 10, None), ("v2", 120, 130, None)])
    assert fleet.post(f"{API}/telemetry", json=stale).status_code == 409
    assert _state(fleet, "v3") == (0, 0, None)


@pytest.mark.parametrize("body, loc", [
    ({}, ["body"]), ({"batches": []}, ["body", "batches"]), ({"batches": {}}, ["body", "batches"]),
    ({"batches": [5]}, ["body", "batches", 0]), ({"batches": [], "x": 1}, ["body", "x"]),
    ({"batches": [{"t": [1.0], "command_ma": [4.0], "position_deg": [0.0]}]}, ["body", "batches", 0, "valve_id"]),
])
def test_fleet_body_shape_errors(fleet, body, loc):
    response = fleet.post(f"{API}/telemetry", json=body)
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == loc


# -- the documents the ingestion routes encode themselves ------------------------------------------

def test_ingestion_answers_conform_to_their_response_models(fleet, samples):
    from app.schemas.telemetry import FleetTelemetryOut, TelemetryOut

    single = fleet.post(f"{API}/valves/v3/telemetry", json=samples.slice(0, 300).body(batch_id="s"))
    assert single.headers["content-type"] == "application/json"
    TelemetryOut.model_validate_json(single.content, strict=False)
    repeat = fleet.post(f"{API}/valves/v3/telemetry", json=samples.slice(0, 300).body(batch_id="s"))
    assert TelemetryOut.model_validate_json(repeat.content).duplicate is True
    body = _fleet_body(samples, [("v1", 0, 200, "a"), ("v2", 0, 300, None), ("v1", 200, 400, "a")])
    out = FleetTelemetryOut.model_validate_json(fleet.post(f"{API}/telemetry", json=body).content)
    assert [r.duplicate for r in out.results] == [False, False, True]
    # and what the models declare is what is sent: no field is dropped by validation
    assert set(single.json()) == set(TelemetryOut.model_fields)
    assert set(single.json()["prognosis"]) <= set(type(TelemetryOut.model_validate_json(single.content).prognosis).model_fields)


def test_ingestion_routes_document_their_body_and_key(client):
    spec = client.get("/openapi.json").json()
    for path in (f"{API}/valves/{{valve_id}}/telemetry", f"{API}/telemetry"):
        op = spec["paths"][path]["post"]
        assert op["security"] == [{"HTTPBearer": []}], path
        assert "application/json" in op["requestBody"]["content"], path
        assert {"200", "401", "403", "409", "413"} <= set(op["responses"]), path
    assert "HTTPBearer" in spec["components"]["securitySchemes"]
