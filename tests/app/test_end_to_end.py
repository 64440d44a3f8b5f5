"""One simulated valve streamed to its end of life through the API: every prognosis the service
stored matches the library's own ingest + predict of the same telemetry, batch by batch."""

from __future__ import annotations

import numpy as np
import pytest
from prognostics import FilterTuning, SurrogateFit, ValveParams, ingest_and_predict_many, initial_estimate
from prognostics.simulate import paper_scenarios, simulate

from app.repositories import valve_models as models_repo
from app.schemas.prognosis import prognosis_document
from tests.app.conftest import API, T0

BATCH = 5000


@pytest.mark.slow
def test_valve_streamed_to_eol_matches_library(registered, db):
    params, tuning = ValveParams(), FilterTuning()
    sim = simulate(paper_scenarios(params)["combined75"], params, rng=np.random.default_rng(11))
    assert sim.truth.eol_s is not None
    tel = sim.telemetry
    t = tel.t_s + T0
    with db.read() as session:
        fit = SurrogateFit.from_dict(models_repo.serving_surrogates(session, ["m1"])["m1"].fit)

    estimate = initial_estimate(params, tuning)
    expected = []
    for i, start in enumerate(range(0, t.size, BATCH)):
        sl = slice(start, start + BATCH)
        body = {"valve_id": "v1", "batch_id": f"b{i}", "t": t[sl].tolist(),
                "command_ma": tel.command_ma[sl].tolist(), "position_deg": tel.position_deg[sl].tolist()}
        response = registered.post(f"{API}/telemetry", json={"batches": [body]})
        assert response.status_code == 200, response.text
        (result, prognosis), = ingest_and_predict_many(
            [(params, tuning, fit, estimate, t[sl], tel.command_ma[sl], tel.position_deg[sl])])
        estimate = result.estimate
        expected.append(prognosis_document(prognosis, rul_cap_s=tuning.rul_cap_s))

    history = registered.get(f"{API}/valves/v1/history", params={"limit": 10_000}).json()["items"]
    assert len(history) == len(expected)
    for snap, lib in zip(history, expected, strict=True):
        got = snap["prognosis"]
        assert got["samples"] == lib["samples"]
        for key in ("rul_s", "rul_full_motion_s", "eol_usage_s"):
            for q in ("mean", "p05", "p50", "p95"):
                assert got[key][q] == pytest.approx(lib[key][q], rel=1e-9), (snap["samples"], key, q)
        assert got["status"] == lib["status"]

    final = registered.get(f"{API}/valves/v1/prognosis").json()
    assert final["samples"] == t.size
    assert final["rul_s"]["p50"] == pytest.approx(expected[-1]["rul_s"]["p50"], rel=1e-9)
    # the valve is worn out: at its true EOL the predicted remaining life is a small fraction of it
    assert final["rul_s"]["p50"] < 0.2 * sim.truth.eol_s, (final["rul_s"], sim.truth.eol_s)
    due = registered.get(f"{API}/maintenance/due", params={"horizon_s": 0.2 * sim.truth.eol_s}).json()
    assert [i["valve_id"] for i in due["items"]] == ["v1"]

    # NE 107: never good once worn out, and failure past the stroke-time limit; alarms raised once each
    for snap in history:
        p = snap["prognosis"]
        if p["status"] == "end_of_life" or p["stroke_time_s"] >= p["max_stroke_time_s"]:
            assert p["ne107"]["category"] == "failure", (snap["samples"], p["ne107"])
    assert final["ne107"]["category"] in ("failure", "maintenance_required"), final["ne107"]
    alarms = registered.get(f"{API}/alarms", params={"state": "all"}).json()["items"]
    active = [a["condition"] for a in alarms if a["state"] == "active"]
    assert len(active) == len(set(active)) and "eol_within_horizon" in active, alarms
    if final["ne107"]["category"] == "failure":
        assert [a["severity"] for a in alarms if a["condition"] == "end_of_life"] == ["failure"]
