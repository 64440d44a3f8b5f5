"""PUT /valves, GET /valves (site filter, RUL sort, pagination), prognosis, history and
GET /maintenance/due."""

from __future__ import annotations

import pytest

from prognostics.quantile_interpolation import interpolation_weight
from tests.app.conftest import API, model_body


def test_register_and_update_valve(client):
    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/models/m2", json=model_body(friction=1.2))
    created = client.put(f"{API}/valves/v1", json={"model_id": "m1", "label": "FV-101", "site": "north"})
    assert created.status_code == 201
    assert created.json()["prognosis"] is None and created.json()["samples"] == 0
    updated = client.put(f"{API}/valves/v1", json={"model_id": "m2", "site": "south"})
    assert updated.status_code == 200
    item = client.get(f"{API}/valves").json()["items"][0]
    assert (item["model_id"], item["label"], item["site"]) == ("m2", None, "south")


def test_valve_on_unknown_model_is_422(client):
    response = client.put(f"{API}/valves/v1", json={"model_id": "nope"})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "model_id"]
    assert client.get(f"{API}/valves").json()["total"] == 0


@pytest.mark.parametrize("path", ["bad id", "x" * 65, "-leading"])
def test_bad_ids_are_422(client, path):
    assert client.put(f"{API}/valves/{path}", json={"model_id": "m1"}).status_code == 422
    assert client.put(f"{API}/models/{path}", json=model_body()).status_code == 422


def test_prognosis_before_and_after_data(registered, samples):
    response = registered.get(f"{API}/valves/v1/prognosis")
    assert response.status_code == 404 and response.json()["type"] == "no_prognosis"
    assert registered.get(f"{API}/valves/ghost/prognosis").status_code == 404
    posted = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 200).body()).json()
    got = registered.get(f"{API}/valves/v1/prognosis").json()
    assert got.pop("replay") is None  # only the latest prognosis says where a replay stands
    assert got == posted["prognosis"]


@pytest.fixture
def fleet(registered, samples):
    """v1..v4 with telemetry of different lengths (different RULs), v5 without; sites alternate."""
    for i, vid in enumerate(("v1", "v2", "v3", "v4", "v5")):
        site = "north" if i % 2 == 0 else "south"
        registered.put(f"{API}/valves/{vid}", json={"model_id": "m1", "site": site})
    for i, vid in enumerate(("v1", "v2", "v3", "v4")):
        response = registered.post(f"{API}/valves/{vid}/telemetry", json=samples.slice(0, 300 + 400 * i).body())
        assert response.status_code == 200
    return registered


def _p50(item):
    return item["prognosis"]["rul_s"]["p50"] if item["prognosis"] else None


def test_list_sorted_by_rul_with_nulls_last(fleet):
    items = fleet.get(f"{API}/valves", params={"sort": "rul"}).json()["items"]
    ruls = [_p50(i) for i in items]
    assert ruls[-1] is None and items[-1]["valve_id"] == "v5"
    assert ruls[:-1] == sorted(ruls[:-1])
    assert len(set(ruls[:-1])) == 4  # the data give four different RULs, so the order means something
    desc = fleet.get(f"{API}/valves", params={"sort": "-rul"}).json()["items"]
    assert [_p50(i) for i in desc] == sorted(ruls[:-1], reverse=True) + [None]


def test_list_filters_by_site_and_paginates(fleet):
    north = fleet.get(f"{API}/valves", params={"site": "north"}).json()
    assert north["total"] == 3 and {i["valve_id"] for i in north["items"]} == {"v1", "v3", "v5"}
    pages = [fleet.get(f"{API}/valves", params={"limit": 2, "offset": o}).json() for o in (0, 2, 4)]
    assert [p["total"] for p in pages] == [5, 5, 5]
    assert [i["valve_id"] for p in pages for i in p["items"]] == ["v1", "v2", "v3", "v4", "v5"]
    assert fleet.get(f"{API}/valves", params={"sort": "bogus"}).status_code == 422
    assert fleet.get(f"{API}/valves", params={"limit": 0}).status_code == 422


def test_list_summary_matches_latest_prognosis(fleet):
    item = next(i for i in fleet.get(f"{API}/valves").json()["items"] if i["valve_id"] == "v2")
    full = fleet.get(f"{API}/valves/v2/prognosis").json()
    assert item["samples"] == full["samples"] and item["last_t"] == full["last_t"]
    summary = item["prognosis"]["rul_s"]
    for key in ("mean", "p05", "p50", "p95"):
        assert summary[key] == full["rul_s"][key]
    assert summary["p05"] <= summary["p10"] <= summary["p50"]
    assert item["prognosis"]["status"] == full["status"]


def test_maintenance_due_at_default_confidence(fleet):
    items = fleet.get(f"{API}/valves").json()["items"]
    p10 = {i["valve_id"]: i["prognosis"]["rul_s"]["p10"] for i in items if i["prognosis"]}
    horizon = sorted(p10.values())[1] + 1e-6  # exactly the two most urgent
    due = fleet.get(f"{API}/maintenance/due", params={"horizon_s": horizon}).json()
    assert due["confidence"] == 0.9
    expected = sorted((v for v in p10 if p10[v] <= horizon), key=p10.get)
    assert [i["valve_id"] for i in due["items"]] == expected and len(expected) == 2
    for item in due["items"]:
        assert item["rul_at_confidence_s"] == pytest.approx(p10[item["valve_id"]], rel=1e-12)
    assert fleet.get(f"{API}/maintenance/due", params={"horizon_s": 0}).json()["items"] == []


def rul_quantile(rul: dict, q: float) -> float:
    lo, hi, w = interpolation_weight(q)
    return rul[lo] + w * (rul[hi] - rul[lo])


@pytest.mark.parametrize("confidence", [0.5, 0.7, 0.95, 0.2])
def test_maintenance_due_at_other_confidences(fleet, confidence):
    items = [i for i in fleet.get(f"{API}/valves").json()["items"] if i["prognosis"]]
    q = {i["valve_id"]: rul_quantile(i["prognosis"]["rul_s"], 1 - confidence) for i in items}
    horizon = sorted(q.values())[2] + 1e-6
    due = fleet.get(f"{API}/maintenance/due", params={"horizon_s": horizon, "confidence": confidence}).json()
    assert [i["valve_id"] for i in due["items"]] == sorted((v for v in q if q[v] <= horizon), key=q.get)
    for item in due["items"]:
        assert item["rul_at_confidence_s"] == pytest.approx(q[item["valve_id"]], rel=1e-9)
    if confidence == 0.5:
        assert all(i["rul_at_confidence_s"] == i["prognosis"]["rul_s"]["p50"] for i in due["items"])


def test_maintenance_due_site_filter_and_validation(fleet):
    due = fleet.get(f"{API}/maintenance/due", params={"horizon_s": 1e12, "site": "south"}).json()
    assert {i["valve_id"] for i in due["items"]} == {"v2", "v4"}
    assert fleet.get(f"{API}/maintenance/due").status_code == 422  # horizon_s is required
    assert fleet.get(f"{API}/maintenance/due", params={"horizon_s": 1, "confidence": 0.99}).status_code == 422
    assert fleet.get(f"{API}/maintenance/due", params={"horizon_s": -1}).status_code == 422


def test_history_since_and_limit(registered, samples):
    posted = [registered.post(f"{API}/valves/v1/telemetry", json=b.body()).json()
              for b in samples.slice(0, 500).batches(100)]
    history = registered.get(f"{API}/valves/v1/history").json()
    assert [s["last_t"] for s in history["items"]] == [p["prognosis"]["last_t"] for p in posted]
    assert [s["prognosis"] for s in history["items"]] == [p["prognosis"] for p in posted]
    assert [s["samples"] for s in history["items"]] == [100, 200, 300, 400, 500]
    assert history["next_since"] is None
    page = registered.get(f"{API}/valves/v1/history", params={"limit": 2}).json()
    assert len(page["items"]) == 2 and page["next_since"] == page["items"][-1]["last_t"]
    rest = registered.get(f"{API}/valves/v1/history", params={"since": page["next_since"]}).json()
    assert [s["samples"] for s in rest["items"]] == [300, 400, 500]
    assert registered.get(f"{API}/valves/ghost/history").status_code == 404
    assert registered.get(f"{API}/valves/v1/history", params={"limit": 0}).status_code == 422


@pytest.mark.parametrize(("sort", "site"), [("rul", None), ("rul_p10", None), ("rul", "north"), ("-rul", None)])
def test_fleet_page_comes_off_an_index(db, sort, site):
    """SQLite: the page query in RUL order walks an index instead of sorting every valve (the
    plan, not a timing: a "TEMP B-TREE" step means a sort of the whole table)."""
    if db.dialect != "sqlite":
        pytest.skip("the plan is checked on SQLite")
    from sqlalchemy import event

    from app.repositories import valves as valves_repo

    captured = []  # the statements as SQLite runs them, values in (the page runs on the driver's cursor)

    def trace(dbapi_connection, *_args) -> None:
        dbapi_connection.set_trace_callback(captured.append)

    event.listen(db.engine, "checkout", trace)
    try:
        with db.read() as session:
            valves_repo.list_page(session, site=site, sort=sort, limit=100, offset=0)
    finally:
        event.remove(db.engine, "checkout", trace)
    statement = next(s for s in captured if "ORDER BY" in s)
    with db.engine.connect() as conn:
        plan = " | ".join(row[-1] for row in conn.exec_driver_sql(f"EXPLAIN QUERY PLAN {statement}"))
    assert "USING INDEX" in plan and "TEMP B-TREE" not in plan, plan


def test_get_one_valve(fleet):
    listed = {i["valve_id"]: i for i in fleet.get(f"{API}/valves").json()["items"]}
    for valve_id in ("v1", "v5"):
        response = fleet.get(f"{API}/valves/{valve_id}")
        assert response.status_code == 200
        assert response.json() == listed[valve_id]
    missing = fleet.get(f"{API}/valves/ghost")
    assert missing.status_code == 404
    assert missing.json() == {"detail": "valve 'ghost' is not registered", "type": "not_found",
                              "errors": [{"msg": "valve 'ghost' is not registered", "type": "not_found",
                                          "loc": ["path", "valve_id"]}]}


def test_a_valve_that_has_not_moved_has_no_capped_rul(registered, samples):
    still = samples.slice(0, 600)
    body = {"t": still.t.tolist(), "command_ma": [12.0] * 600, "position_deg": [45.0] * 600}
    prognosis = registered.post(f"{API}/valves/v1/telemetry", json=body).json()["prognosis"]
    assert prognosis["unbounded_fraction"] > 0.5
    assert prognosis["rul_s"]["p50"] is None and prognosis["rul_s"]["mean"] is None
    assert prognosis["rul_unbounded_reason"].endswith("the valve has hardly moved, so its usage barely wears it")
    item = registered.get(f"{API}/valves/v1").json()
    assert item["prognosis"]["rul_s"]["p50"] is None


def test_prognosis_carries_usage_rate_and_eol_dates(registered, samples):
    from app.services.usage_rate import calendar_date

    p = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 1000).body()).json()["prognosis"]
    span = float(samples.t[999] - samples.t[0])
    rate = p["usage_time_s"] / span  # streamed without gaps: one usage second per second, nearly
    assert p["usage_rate"]["usage_h_per_day"] == pytest.approx(rate * 24)
    assert (p["usage_rate"]["std_h_per_day"], p["usage_rate"]["days"]) == (None, 0)
    assert p["eol_date"]["p50"] == calendar_date(p["last_t"] + p["rul_s"]["p50"] / rate)


def test_due_by_calendar_days(registered, samples):
    p = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 1000).body()).json()["prognosis"]
    p10_days = p["rul_s"]["p10"] / p["usage_rate"]["high"] / 86400
    near = registered.get(f"{API}/maintenance/due", params={"horizon_days": p10_days * 1.01}).json()
    assert [i["valve_id"] for i in near["items"]] == ["v1"] and near["horizon_days"] == p10_days * 1.01
    assert near["items"][0]["due_date"] is not None
    far = registered.get(f"{API}/maintenance/due", params={"horizon_days": p10_days * 0.99}).json()
    assert far["items"] == []
    both = registered.get(f"{API}/maintenance/due", params={"horizon_days": p10_days * 1.01, "horizon_s": 1.0})
    assert both.json()["items"] == []  # both horizons must hold
    missing = registered.get(f"{API}/maintenance/due")
    assert missing.status_code == 422 and missing.json()["errors"][0]["loc"] == ["query", "horizon_s"]


def test_the_prognosis_is_read_in_the_read_pool_with_the_requests_log_fields(registered, samples, monkeypatch):
    import threading

    from app.observability.requests import request_id_var, valve_id_var
    from app.services import valves as service

    assert registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 300).body()).status_code == 200
    seen = {}
    read = service.get_prognosis

    def spy(db, *, valve_id):
        seen.update(thread=threading.current_thread().name, request_id=request_id_var.get(), valve=valve_id_var.get())
        return read(db, valve_id=valve_id)

    monkeypatch.setattr(service, "get_prognosis", spy)
    response = registered.get(f"{API}/valves/v1/prognosis", headers={"X-Request-ID": "poll-42"})
    assert response.status_code == 200 and response.json()["valve_id"] == "v1"
    assert seen == {"thread": seen["thread"], "request_id": "poll-42", "valve": "v1"}
    assert seen["thread"].startswith("valve-health-read")
    assert registered.get(f"{API}/valves/ghost/prognosis").status_code == 404
