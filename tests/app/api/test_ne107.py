"""NE 107 status through the API (prognosis, GET /valves/{id}, the listing sorted and filtered by
category, the model's rules) and NE 43 loop faults: accepted, stored, kept out of the filter."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.models import Valve
from app.repositories.samples import unpack
from tests.app.conftest import API, model_body
from tests.app.stored import batches_of


def _body(s, mask=None, **extra):
    keep = slice(None) if mask is None else mask
    return {"t": s.t[keep].tolist(), "command_ma": s.command_ma[keep].tolist(),
            "position_deg": s.position_deg[keep].tolist(), **extra}


def test_loop_fault_samples_are_stored_but_kept_out_of_the_filter(registered, samples, db):
    registered.put(f"{API}/valves/v2", json={"model_id": "m1"})
    batch = samples.slice(0, 400)
    faulty = batch.command_ma.copy()
    faulty[[10, 11, 200, 399]] = [2.0, 0.0, 22.5, 24.0]  # NE 43: below 3.6 / above 21 mA
    with_faults = {"t": batch.t.tolist(), "command_ma": faulty.tolist(), "position_deg": batch.position_deg.tolist()}
    clean = np.ones(batch.t.size, dtype=bool)
    clean[[10, 11, 200, 399]] = False
    r1 = registered.post(f"{API}/valves/v1/telemetry", json=with_faults)
    r2 = registered.post(f"{API}/valves/v2/telemetry", json=_body(batch, clean))
    assert (r1.status_code, r1.json()["accepted"], r2.json()["accepted"]) == (200, 400, 396)
    with db.read() as session:
        v1, v2 = session.get(Valve, "v1"), session.get(Valve, "v2")
        # the same filter state as the batch without the loop-fault samples
        assert v1.estimate == v2.estimate and v1.samples == v2.samples == 396
        assert v1.last_t == float(batch.t[-1])  # the batch itself counts up to its last sample
        stored = batches_of(session, "v1")[0]
        assert stored.n == 400 and unpack(stored.command_ma).tolist() == faulty.tolist()
    p1, p2 = r1.json()["prognosis"], r2.json()["prognosis"]
    assert p1["rul_s"] == p2["rul_s"] and p1["friction"] == p2["friction"]
    assert p1["ne107"]["category"] == "check_function"
    assert [r["code"] for r in p1["ne107"]["reasons"]] == ["loop_fault", "learning"]
    assert p1["ne107"]["reasons"][0]["message"] == (
        "4 command samples outside 3.6..21 mA (NAMUR NE 43 loop fault) in the latest batch; kept out of the filter")
    assert [r["code"] for r in p2["ne107"]["reasons"]] == ["learning"]
    # the next clean batch clears the loop fault
    after = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(400, 500).body()).json()
    assert [r["code"] for r in after["prognosis"]["ne107"]["reasons"]] == ["learning"]


def test_a_batch_of_loop_faults_only_leaves_the_estimate_as_it_was(registered, samples, db):
    first = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body()).json()
    broken = samples.slice(100, 150).body()
    broken["command_ma"] = [1.0] * 50  # a broken loop
    response = registered.post(f"{API}/valves/v1/telemetry", json=broken)
    assert response.status_code == 200 and response.json()["accepted"] == 50
    prognosis = response.json()["prognosis"]
    assert prognosis["samples"] == first["prognosis"]["samples"] == 100
    assert prognosis["ne107"]["reasons"][0]["code"] == "loop_fault"
    valve = registered.get(f"{API}/valves/v1").json()
    assert (valve["samples"], valve["batches"], valve["last_t"]) == (100, 2, broken["t"][-1])
    assert valve["ne107"]["category"] == "check_function"
    # a first batch of nothing but loop faults: no estimate, no prognosis, still classified
    registered.put(f"{API}/valves/v3", json={"model_id": "m1"})
    only = registered.post(f"{API}/valves/v3/telemetry", json=broken)
    assert only.status_code == 200 and only.json()["prognosis"] is None
    v3 = registered.get(f"{API}/valves/v3").json()
    assert v3["prognosis"] is None and v3["batches"] == 1
    assert [r["code"] for r in v3["ne107"]["reasons"]] == ["loop_fault", "no_data"]


@pytest.mark.parametrize("value", [-0.01, 24.01])
def test_currents_outside_0_to_24_ma_stay_422(registered, samples, value):
    body = samples.slice(0, 20).body()
    body["command_ma"][3] = value
    response = registered.post(f"{API}/valves/v1/telemetry", json=body)
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "command_ma", 3]
    assert registered.get(f"{API}/valves/v1").json()["batches"] == 0


def test_status_in_the_valve_the_prognosis_and_the_listing(registered, samples):
    for vid in ("v2", "v3"):
        registered.put(f"{API}/valves/{vid}", json={"model_id": "m1", "site": "south"})
    registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body())
    faulty = samples.slice(0, 100).body()
    faulty["command_ma"][0] = 22.0
    registered.post(f"{API}/valves/v2/telemetry", json=faulty)
    v1 = registered.get(f"{API}/valves/v1").json()
    assert v1["ne107"] == registered.get(f"{API}/valves/v1/prognosis").json()["ne107"]
    assert v1["ne107"]["category"] == "check_function" and v1["received_at"] is not None
    assert registered.get(f"{API}/valves/v3").json()["ne107"] == {"category": "check_function", "reasons": [
        {"code": "no_data", "category": "check_function", "message": "no telemetry accepted in this life yet"}]}
    listing = registered.get(f"{API}/valves", params={"ne107": "check_function"}).json()
    assert listing["total"] == 3 and all(i["ne107"]["category"] == "check_function" for i in listing["items"])
    assert registered.get(f"{API}/valves", params={"ne107": ["good", "failure"]}).json()["total"] == 0
    assert registered.get(f"{API}/valves", params={"ne107": "green"}).status_code == 422
    assert registered.get(f"{API}/valves", params={"sort": "-ne107"}).status_code == 200


def test_listing_sorts_by_category_most_severe_first(registered, samples, db):
    for vid in ("v2", "v3"):
        registered.put(f"{API}/valves/{vid}", json={"model_id": "m1"})
    for vid in ("v1", "v2", "v3"):
        registered.post(f"{API}/valves/{vid}/telemetry", json=samples.slice(0, 50).body())
    with db.write() as session:  # as if classified failure, good and maintenance_required
        for vid, rank, category in (("v1", 4, "good"), ("v2", 0, "failure"), ("v3", 3, "maintenance_required")):
            valve = session.get(Valve, vid)
            valve.ne107_rank, valve.ne107 = rank, {"category": category, "reasons": []}
    order = [i["valve_id"] for i in registered.get(f"{API}/valves", params={"sort": "ne107"}).json()["items"]]
    assert order == ["v2", "v3", "v1"]
    desc = [i["valve_id"] for i in registered.get(f"{API}/valves", params={"sort": "-ne107"}).json()["items"]]
    assert desc == ["v1", "v3", "v2"]
    good = registered.get(f"{API}/valves", params={"ne107": "good"}).json()["items"]
    assert [i["valve_id"] for i in good] == ["v1"]


def test_stale_telemetry_by_the_servers_receive_time_and_the_models_rules(client, samples):
    body = model_body()
    # a limit wide enough that the GET right after the POST is inside it on a loaded CI host
    body["ne107"] = {"stale_after_s": 3.0, "planning_horizon_s": 3600.0}
    created = client.put(f"{API}/models/m1", json=body)
    assert created.status_code == 201
    rules = created.json()["ne107"]
    assert (rules["stale_after_s"], rules["planning_horizon_s"], rules["confidence"]) == (3.0, 3600.0, 0.9)
    client.put(f"{API}/valves/v1", json={"model_id": "m1"})
    # the samples' own timestamps are years old; only the receive time counts
    client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 50).body())
    assert "stale_telemetry" not in [r["code"] for r in client.get(f"{API}/valves/v1").json()["ne107"]["reasons"]]
    time.sleep(3.1)
    reasons = {r["code"]: r for r in client.get(f"{API}/valves/v1").json()["ne107"]["reasons"]}
    assert set(reasons) == {"learning", "stale_telemetry"}
    assert reasons["stale_telemetry"]["message"].endswith("(limit 3 s)")
    assert "stale_telemetry" in [r["code"] for r in client.get(f"{API}/valves/v1/prognosis").json()["ne107"]["reasons"]]
    assert client.get(f"{API}/valves", params={"ne107": "check_function"}).json()["total"] == 1
    # changing only the rules keeps the model's version
    body["ne107"] = {"stale_after_s": 60.0}
    changed = client.put(f"{API}/models/m1", json=body).json()
    assert (changed["version"], changed["ne107"]["stale_after_s"], changed["ne107"]["planning_horizon_s"]) == (
        1, 60.0, 604800.0)


@pytest.mark.parametrize("rules, field", [({"confidence": 1.0}, "confidence"),
                                          ({"stale_after_s": 0}, "stale_after_s"),
                                          ({"travel_deviation_deg": "5"}, "travel_deviation_deg"),
                                          ({"bogus": 1.0}, "bogus")])
def test_bad_rules_are_422_naming_the_field(client, rules, field):
    response = client.put(f"{API}/models/m1", json={**model_body(), "ne107": rules})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "ne107", field]
    assert client.get(f"{API}/models/m1").status_code == 404
